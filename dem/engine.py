"""The engine's public names in one place (a facade over the modules that hold them).

One concern a module, after jax-md's space / partition / energy / simulate:

- :mod:`dem.state`: the particle state (:class:`State`, the kinds ``BED``, ``PROJECTILE``);
- :mod:`dem.geometry`: where a pour places particles, where the bed's surface is;
- :mod:`dem.simulation`: the step: :class:`Simulation` picks the kernels a scene's effects need
  (``effects_plan``) and integrates with velocity Verlet; :class:`DemInstability`,
  :class:`WallBreach`; the contact time and the time step;
- :mod:`dem.stages`: pour, impact, the probes;
- :mod:`dem.checkpoint`: save and restore a run bit for bit;
- :mod:`dem.kernels`: the private numba kernels on plain arrays.
"""

from .checkpoint import load_checkpoint, save_checkpoint
from .geometry import bed_surface, pour_positions, rough_base_positions
from .scene import ImpactStage, PourStage
from .simulation import DemInstability, Simulation, WallBreach, contact_time, time_step
from .stages import Probes, add_projectile, run_impact, run_pour, run_stage, run_with_probes
from .state import BED, FIXED, PROJECTILE, State

__all__ = ["State", "Simulation", "DemInstability", "WallBreach", "contact_time", "time_step",
           "bed_surface", "pour_positions", "rough_base_positions", "run_stage", "add_projectile", "run_with_probes",
           "run_impact", "run_pour", "save_checkpoint", "load_checkpoint", "Probes",
           "ImpactStage", "PourStage", "BED", "PROJECTILE", "FIXED"]
