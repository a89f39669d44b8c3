"""The wet, inclined layer of the experiment, simulated: its scenes, its preparation, the tilt
test that measures theta_m, and an impact shot with the simulated accelerometer.

The set-up (what the lab does, at DEM scale; see :class:`LayerSpec` for every number):

- a layer of frictional grains (d = 10 mm, 1 g, 20 % dispersion) on a base of glued beads
  (fixed particles, the lab's roughened base), poured dry into a box and then wetted: bridges
  of the volume :func:`dem.wetlayer.wet.bridge_volume` gives for its water content W, between every
  pair within the rupture distance (``bridge_formation = "reach"``, the default) or, as the
  wet campaign presets have it, at every contact, each then holding until its grains part
  beyond the rupture distance (``"contact"``, Lian et al. 1993) (a dry pour, then bridges
  switched on: a wet pour from the lattice freezes it into a packing of ~0.3);
- tilted by turning gravity about y (+x downslope). A wet layer stands on its own, so for
  W > 0 the box's downslope wall is removed and the base runs on downslope: the layer can slip
  as a whole over it, as the lab's does on its base. A dry layer needs its container: for W = 0
  the box stays closed, and its top flows (as the lab's dry piles do);
- the bridges pull only grains (no bridges to the side walls, which only guide the layer);
- the Bond number: the lab's grains give Bo = F_cap / (m g) = 110, but a cohesive slab's
  angle is set by its cohesion against its own weight, c / (rho g h) ~ Bo d / h (Mohr-Coulomb):
  a 6 d layer with Bo = 110 is 12x stronger than the lab's 70-grain layer and hangs on its base
  at 89 deg. ``bond = "slab"`` (the default) keeps the lab's Bo d / h: Bo = 110 x (h/d) / 70
  = 9.4 for 6 d, which gives theta_m = 84 deg at W = 0.0069 with bridges within reach and 74.5
  deg with bridges on contact (measured), above the lab's 68.4: the slab rule is right to ~30 %
  in cohesion, and near 90 deg the angle is steep in it. ``bond = "grain"`` keeps Bo = 110; a
  number sets it (the ``wet`` campaign preset: 8.0 with bridges on contact, calibrated on the
  lab's plateau angle).

Time and acceleration: the DEM's own (g = 9.80665 m/s2 in both, so the block model compares
like with like); the accelerometer's record is written on the lab's clock, t_lab = t_dem
sqrt(D_lab / D_dem) (the paper's time unit T = sqrt(D/g), D the projectile's diameter), at 50
kS/s of that scaled time.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..checkpoint import load_checkpoint, save_checkpoint
from ..files import atomic_savez
from ..geometry import rough_base_positions, touch_height
from ..run import initial_state
from ..scene import PourStage, TiltStage, parse_scene
from ..simulation import Simulation
from ..stages import run_pour, run_tilt, tilted_gravity
from ..state import FIXED, PROJECTILE, State
from . import wet
from .sensor import SensorModel, sensor_record, sensor_rng

__all__ = ["LayerSpec", "pour_doc", "layer_doc", "prepare_layer", "tilt_test", "impact_shot",
           "lab_time_scale", "lab_record", "baseline_departure", "projectile_contact_time",
           "LAB_LAYER_GRAINS",
           "LAB_PROJECTILE_D_M", "LAB_RATE_HZ", "SHOT_MAX_OVERLAP", "SHOT_QUIET_SIGMA",
           "SHOT_MAX_HOLD_S", "slab_bond_number", "footprint_for_depth",
           "SURFACE_ROUGHNESS_D"]

#: The lab layer's thickness in grains (Z / d_g = 28 mm / 0.4 mm) and its projectile (6 mm).
LAB_LAYER_GRAINS = 70.0
LAB_PROJECTILE_D_M = 6e-3
#: The lab's accelerometer sampling rate [Hz] (paper: 50 kS/s), on the scaled clock.
LAB_RATE_HZ = 5e4
#: Packing fraction of the poured, wetted layer, to size the grain count [-] (measured: 0.499 -
#: 0.509 for the default layer, seeds 1 and 2; the layer's thickness then comes out at its
#: nominal value, plus ~0.3 d of surface roughness in the 98 % quantile of the grains' tops).
POURED_PHI = 0.505
#: The stability limit of an impact on the layer [grain diameters] (the engine's max_overlap,
#: 0.1 elsewhere). The layer's spring is soft (chosen for a quasi-static tilt), and the wet
#: presets' 10.5 g projectile at up to 3.5 m/s makes overlaps of up to 0.11 d: a shot at
#: 3.47 m/s on a layer of W = 0.02 at 60 deg (AMD EPYC; every shot of the Intel Xeon's run
#: stayed below 0.1) reached 0.109 d once, transiently, and ran on stably with a higher limit,
#: where the default limit had stopped it as an instability. Every shot records its largest
#: overlap (max_overlap_d), and the campaign prints the largest of them.
SHOT_MAX_OVERLAP = 0.2
#: A shot's baseline must be quiet: no sample of its pre-impact record (on the lab's clock, as
#: labkit reads it) more than this many robust standard deviations (1.4826 MAD) from the
#: record's median [-]. Stricter than the onset threshold a lab's reduction uses (labkit's
#: default 8 sigma), so that the onset is never found inside the baseline. On the AMD EPYC 4 of
#: 79 records of the wet campaign still settled from the tilt after the fixed 0.05 s hold (the
#: first samples 8.7 sigma off, or falling from 10.5 to 5.5 m/s2) and labkit rejected them
#: ("no room for a baseline"); the Intel Xeon's run happened to start every record quietly.
SHOT_QUIET_SIGMA = 6.0
#: The longest a shot holds the layer at its angle waiting for a quiet baseline [s of DEM
#: time]; a shot still not quiet then is shot anyway and says so (``baseline_quiet``).
SHOT_MAX_HOLD_S = 0.25

#: What a poured layer's measured thickness (98 % quantile of the grains' tops above the glued
#: beads) exceeds its nominal thickness by [d] (measured in benchmarks/tilt_thickness.py:
#: 0.50, 0.39, 0.25 and 0.09 d at 5, 6, 8 and 10 d; 0.4 d is the 6 d layer's).
SURFACE_ROUGHNESS_D = 0.4


def slab_bond_number(thickness_d: float, ref_thickness_d: float = 6.0,
                     ref_bond: float = 8.0) -> float:
    """The Bond number [-] that keeps a layer of ``thickness_d`` [d] at the slip angle of a
    calibrated one (``ref_bond`` at ``ref_thickness_d``: the wet preset's 8.0 at 6 d, which
    gives the paper's plateau 68.4 deg).

    A cohesive slab on its base slips where sin(theta_m) = mu cos(theta_m) + C d / h (the
    Mohr-Coulomb slab of benchmarks/tilt_thickness.py: Halsey & Levine 1998, PRL 80, 3141;
    Nowak et al. 2005, Nature Phys. 1, 50), with C = c / (rho g d) the cohesion of the
    bridges, proportional to their force, i.e. to the Bond number. The same theta_m at another
    h needs the same C d / h: Bo proportional to h, whatever mu. The thickness is the
    measured one (nominal + :data:`SURFACE_ROUGHNESS_D`)."""
    if not thickness_d > 0 or not ref_thickness_d > 0:
        raise ValueError("thickness_d and ref_thickness_d must be > 0 [d]")
    return ref_bond * (thickness_d + SURFACE_ROUGHNESS_D) / (ref_thickness_d
                                                            + SURFACE_ROUGHNESS_D)


def footprint_for_depth(thickness_d: float, beta0: float, gamma2: float,
                        wall_amplitude: float = 0.20) -> int:
    """The side [d] of a square layer whose side walls lie where the attenuation law's
    Gaussian profile at the layer's base, exp(-beta r~^2) with beta = beta0 Z~^-gamma2 (paper,
    Eq. 4; Z~ the measured thickness in grains: nominal + :data:`SURFACE_ROUGHNESS_D`), has
    fallen to ``wall_amplitude`` of its axis value (dem.bed.fit's ``wall`` check, 20 %), rounded
    up to whole grains: k from the law then integrates a profile that fits inside the base."""
    if not thickness_d > 0 or not beta0 > 0 or not 0 < wall_amplitude < 1:
        raise ValueError("need thickness_d > 0 [d], beta0 > 0 and 0 < wall_amplitude < 1")
    beta = beta0 * (thickness_d + SURFACE_ROUGHNESS_D) ** (-gamma2)
    return int(math.ceil(2.0 * math.sqrt(math.log(1.0 / wall_amplitude) / beta)))


@dataclass(frozen=True)
class LayerSpec:
    """One simulated layer. Lengths in grain diameters where the name says ``_d``.

    Attributes
    ----------
    W : float
        Water content [-] (0: dry).
    length_d, width_d, thickness_d : float
        Layer size along x (downslope), y, and its thickness [d].
    base_length_d : float
        Length of the glued base along x [d] (beyond the layer: where a slipping layer goes).
    grain_d_m, mass_kg, dispersion : float
        Grain diameter [m], mass of a mean grain [kg], relative half-width of sizes [-].
    kn_Npm, restitution, mu_pp, mu_pw : float
        Linear spring [N/m] (soft: a quasi-static test; the largest overlap, under a bridge's
        pull, stays ~0.5 % of d), restitution, friction grain-grain and grain-wall.
    bond : str or float
        "slab" (keep the lab's Bo d / h), "grain" (keep Bo = 110) or a Bond number.
    bridge_formation : str
        "reach": a bridge acts between any two grains within the rupture distance; "contact":
        it forms where grains touch (at wetting, and at every later contact) and breaks
        beyond the rupture distance (Lian et al. 1993; dem.scene.Cohesion.formation).
    contact_angle_deg : float
        Water on glass: 0.
    seed : int
        Realisation (the pour's lattice jitter and sizes, the base's jitter).
    dt_fraction : float
        dt as a fraction of the contact time.
    """

    W: float
    length_d: float = 16.0
    width_d: float = 12.0
    thickness_d: float = 6.0
    base_length_d: float = 40.0
    grain_d_m: float = 0.01
    mass_kg: float = 1e-3
    dispersion: float = 0.2
    kn_Npm: float = 2e4
    restitution: float = 0.5
    mu_pp: float = 0.5
    mu_pw: float = 0.5
    bond: str | float = "slab"
    bridge_formation: str = "reach"
    contact_angle_deg: float = 0.0
    seed: int = 0
    dt_fraction: float = 0.05
    extra: dict = field(default_factory=dict)

    @property
    def bond_number(self) -> float:
        """The Bond number F_cap / (m g) the layer's bridges get [-]."""
        lab = wet.bond_number(wet.WATER_SURFACE_TENSION_NPM, wet.LAB_GRAIN_DIAMETER_M,
                              wet.LAB_DENSITY_KGPM3)
        if self.bond == "slab":
            return lab * self.thickness_d / LAB_LAYER_GRAINS
        if self.bond == "grain":
            return lab
        return float(self.bond)

    @property
    def density_kgpm3(self) -> float:
        return self.mass_kg / (math.pi / 6 * self.grain_d_m**3)

    @property
    def surface_tension_Npm(self) -> float:
        """The scaled surface tension that gives :attr:`bond_number` [N/m]."""
        return wet.scaled_surface_tension(self.grain_d_m, self.density_kgpm3, self.bond_number,
                                          self.contact_angle_deg)

    @property
    def count(self) -> int:
        v = self.length_d * self.width_d * self.thickness_d
        return int(round(v * POURED_PHI / (math.pi / 6)))

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(bond_number=self.bond_number, surface_tension_Npm=self.surface_tension_Npm,
                 count=self.count)
        return d


def _base_doc(spec: LayerSpec) -> dict:
    d = spec.grain_d_m
    return {"particles": {"diameter_m": d, "dispersion": spec.dispersion, "mass_kg": spec.mass_kg,
                          "count": spec.count, "seed": int(spec.seed)},
            "contact": {"law": "hooke", "stiffness_Npm": spec.kn_Npm,
                        "restitution": spec.restitution},
            "friction": {"mu_pp": spec.mu_pp, "mu_pw": spec.mu_pw},
            "rough_base": {"diameter_m": d, "spacing": 1.2, "jitter": 0.1, "seed": int(spec.seed),
                           "region_m": [0.0, spec.base_length_d * d, 0.0, spec.width_d * d]},
            "time": {"dt_fraction": spec.dt_fraction, "max_speed_mps": 1.0}}


def pour_doc(spec: LayerSpec) -> dict:
    """The dry pour: a closed box of the layer's size on the long base."""
    doc = _base_doc(spec)
    d = spec.grain_d_m
    doc["walls"] = [{"type": "box", "lower_m": [0.0, 0.0, 0.0],
                     "upper_m": [spec.length_d * d, spec.width_d * d, 6 * spec.thickness_d * d]}]
    return doc


def layer_doc(spec: LayerSpec, theta_deg: float = 0.0) -> dict:
    """The wetted layer at inclination theta: floor, side walls along y, the upslope wall, and
    the downslope wall only for a dry layer; bridges between grains (and glued beads)."""
    doc = _base_doc(spec)
    d = spec.grain_d_m
    L, Wd = spec.length_d * d, spec.width_d * d
    walls = [{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]},
             {"type": "plane", "point_m": [0, 0, 0], "normal": [0, 1, 0]},
             {"type": "plane", "point_m": [0, Wd, 0], "normal": [0, -1, 0]},
             {"type": "plane", "point_m": [0, 0, 0], "normal": [1, 0, 0]}]
    if spec.W == 0:
        walls.append({"type": "plane", "point_m": [L, 0, 0], "normal": [-1, 0, 0]})
    else:
        walls.append({"type": "plane", "point_m": [spec.base_length_d * d, 0, 0],
                      "normal": [-1, 0, 0]})  # the far end of the base
        doc["cohesion"] = {"surface_tension_Npm": spec.surface_tension_Npm,
                           "contact_angle_deg": spec.contact_angle_deg,
                           "bridge_volume_m3": wet.bridge_volume(spec.W, d), "walls": False}
        if spec.bridge_formation != "reach":  # (the scenes of "reach" layers as before)
            doc["cohesion"]["formation"] = spec.bridge_formation
    doc["walls"] = walls
    g = tilted_gravity(wet.STANDARD_GRAVITY_MPS2, theta_deg)
    doc["gravity"] = {"vector_mps2": [float(v) for v in g]}
    return doc


def _scene(doc):
    text = json.dumps(doc, sort_keys=True)
    return parse_scene(json.loads(text), text)


def prepare_layer(spec: LayerSpec, out_path, progress: bool = False, threads=None) -> dict:
    """Pour the layer dry in its box on the long base, let it settle, wet it (the layer scene
    at theta = 0, bridges on) and let it settle again; checkpoint to ``out_path`` (the layer
    scene's). Returns what it took and the layer's packing fraction and thickness."""
    t0 = time.perf_counter()
    sc_pour = _scene(pour_doc(spec))
    st = initial_state(sc_pour, spacing=1.05)
    xb, rb = rough_base_positions(sc_pour)  # the whole base (region_m), not only the box's
    mob = st.kind != FIXED
    mb = spec.density_kgpm3 * math.pi / 6 * (2 * rb) ** 3
    st = State.new(np.vstack([xb, st.x[mob]]), np.concatenate([rb, st.r[mob]]),
                   np.concatenate([mb, st.m[mob]]),
                   kind=np.concatenate([np.full(len(xb), FIXED, np.int8),
                                        np.zeros(int(mob.sum()), np.int8)]))
    sim = Simulation(sc_pour, st, threads=threads)
    pour = run_pour(sim, PourStage(ke_threshold_J=1e-9, max_time_s=1.0, min_time_s=0.25,
                                   relax_damping_kgps=0.01), progress)
    sc = _scene(layer_doc(spec, 0.0))
    sim2 = Simulation(sc, sim.state, dt=sim.dt, threads=threads)
    settle = run_pour(sim2, PourStage(ke_threshold_J=1e-9, max_time_s=0.3, min_time_s=0.1,
                                      relax_damping_kgps=0.01), progress)
    s = sim2.state
    mv = sim2.move
    d = spec.grain_d_m
    top = float(np.quantile(s.x[mv, 2] + s.r[mv], 0.98))
    z_base = d  # the glued beads' tops
    vol = float(np.sum(4 / 3 * np.pi * s.r[mv] ** 3))
    phi = vol / (spec.length_d * d * spec.width_d * d * (top - z_base))
    info = {"pour_wall_s": pour["wall_s"], "settle_wall_s": settle["wall_s"],
            "wall_s": time.perf_counter() - t0, "grains": int(mv.sum()),
            "glued_beads": int(len(xb)), "packing_fraction": phi,
            "thickness_d": (top - z_base) / d, "dt_s": sim2.dt, "spec": spec.to_dict()}
    save_checkpoint(out_path, sim2, {"layer": info})
    return info


def _load(spec: LayerSpec, layer_path, theta_deg: float, threads=None) -> Simulation:
    """A checkpoint of the layer (prepared, or on the tilt's way up), gravity at theta.

    (Changing the spring for the impact does not work: carried over to a 100x stiffer spring,
    the overlaps the bridges' pull made, ~F_cap / k_n, store 100x the energy and throw the
    layer down the slope even 20 deg below its angle: measured.)"""
    sc = _scene(layer_doc(spec, 0.0))
    sim = load_checkpoint(layer_path, sc, threads=threads)
    sim.g[:] = tilted_gravity(float(np.linalg.norm(sim.g)), theta_deg)
    return sim


def tilt_test(spec: LayerSpec, layer_path, out_path, rate_deg_per_s: float = 10.0,
              start_deg: float = 10.0, max_deg: float = 89.0, save_at_deg=(),
              checkpoint_dir=None, threads=None, dt_fraction: float | None = None) -> dict:
    """The tilt test on a prepared layer: theta_m is the angle where the layer slips (dem.stages
    .run_tilt: its mean downslope displacement passes 0.5 d). Writes the traces and the
    grains' positions at the start and at the slip (for pictures) to ``out_path``; with
    ``save_at_deg``, checkpoints of the layer as the tilt passes those angles
    (``checkpoint_dir/at_DEG.npz``: the shots start from them, on the layer's quasi-static way
    up, not from a sudden tilt, which fails a layer well below the angle of a slow tilt).
    ``dt_fraction`` [t_c]: integrate with this time step instead of the layer's own (the same
    packing at another dt: benchmarks/tilt_convergence.py)."""
    sim = _load(spec, layer_path, start_deg, threads)
    if dt_fraction is not None:
        sim.dt *= dt_fraction / spec.dt_fraction
    s = sim.state
    x_start = s.x[np.argsort(s.ids)].copy()
    saved = {}

    def keep(sm, angle):
        p = Path(checkpoint_dir) / f"at_{angle:g}.npz"
        save_checkpoint(p, sm, {"theta_deg": float(angle), "gravity_mps2": sm.g.tolist()})
        saved[float(angle)] = str(p)

    res = run_tilt(sim, TiltStage(start_deg=start_deg, rate_deg_per_s=rate_deg_per_s,
                                  max_deg=max_deg, slip_displacement_d=0.5),
                   at_angles=save_at_deg if checkpoint_dir else (), on_angle=keep)
    res["checkpoints"] = {f"{k:g}": v for k, v in saved.items()}
    order = np.argsort(s.ids)
    trace = res.pop("trace")
    arrays = {f"trace_{k}": v for k, v in trace.items()}
    arrays.update(x_start=x_start, x_end=s.x[order], kind=s.kind[order])
    meta = {k: v for k, v in res.items()}
    meta.update(spec=spec.to_dict())
    atomic_savez(out_path, meta=np.array(json.dumps(meta, default=float)), **arrays)
    return meta


def lab_time_scale(projectile_d_m: float) -> float:
    """t_lab / t_dem = sqrt(D_lab / D_dem): the paper's time unit T = sqrt(D/g) [-]."""
    return math.sqrt(LAB_PROJECTILE_D_M / projectile_d_m)


def baseline_departure(accel) -> float:
    """The largest departure of a record from its median, in robust standard deviations
    (1.4826 MAD) [-]: 0 for a constant (or empty) record, inf for one whose MAD is 0 but not
    constant. The median and sigma are labkit's own (labkit.reduce.robust_noise, what its
    onset rule measures a record's noise with), so the shots' quiet test and a lab's
    reduction of the same record agree."""
    from labkit.reduce import robust_noise

    a = np.asarray(accel, dtype=np.float64)
    if not len(a):
        return 0.0
    med, sigma = robust_noise(a)
    top = float(np.abs(a - med).max())
    if sigma == 0.0:
        return 0.0 if top == 0.0 else math.inf
    return top / sigma


def impact_shot(spec: LayerSpec, layer_path, out_path, theta_deg: float, speed_mps: float,
                creep_s: float = 0.05, pre_s: float = 0.02, after_s: float = 0.25,
                collapse_d: float = 0.5, projectile_d: float = 1.0,
                projectile_mass_kg: float | None = None, threads=None,
                quiet_sigma: float = SHOT_QUIET_SIGMA, max_hold_s: float = SHOT_MAX_HOLD_S,
                rate_hz: float = LAB_RATE_HZ, sensor: SensorModel | None = None,
                sensor_key=(0,)) -> dict:
    """A projectile of ``projectile_d`` grain diameters and ``projectile_mass_kg`` (default: a
    grain's mass times projectile_d^3) hits the layer's centre perpendicularly at
    ``speed_mps`` with the layer at ``theta_deg``; the simulated accelerometer records the
    base's centre.

    1. The layer, from ``layer_path`` (a checkpoint of the tilt test passing theta), is held
       at theta for ``creep_s``.
    2. ``pre_s`` of record before the projectile touches (the accelerometer's baseline). The
       baseline must be quiet (:func:`baseline_departure` of its record on the lab's clock at
       ``rate_hz`` at most ``quiet_sigma``): while it is not, the layer is held another
       ``pre_s`` and the window recorded again, up to ``max_hold_s`` of hold in all; a shot
       quiet at once is what it was with a fixed hold, bit for bit. The hold, the departure
       and whether it is quiet are in the result (``hold_s``, ``baseline_departure_sigma``,
       ``baseline_quiet``).
    3. The impact, for ``after_s``. The outcome is ``collapse`` when the mean downslope
       displacement of the layer's grains from the moment of impact exceeds ``collapse_d``
       grain diameters by then, else ``crater`` (the layer holds).

    The accelerometer: the mean normal contact acceleration (f_z / m, gravity excluded) of the
    grains within 2 d of the axis through the impact point and within 1.5 d above the glued
    beads, every step [m/s2] (the paper's DEM observable at the base; the lab's sensor sits
    under the base's centre). The record a lab would have of it, on the lab's clock
    (``t_lab_s``, ``accel_lab_mps2``): through ``sensor`` (:class:`dem.wetlayer.sensor.SensorModel`:
    band limit, sampling at its rate, noise seeded by ``sensor_key``), or without one the
    DEM's record sampled at ``rate_hz`` (:func:`lab_record`); the quiet test of step 2 reads
    that record, as labkit will. Written with the grains' positions before and after and the
    layer's mean downslope displacement every ~1 ms from the impact on (``motion_t_s``,
    ``motion_downslope_m``).

    A control (``speed_mps`` = 0) places the same projectile at rest where a shot's starts:
    it differs from a shot in the speed alone.
    """
    d = spec.grain_d_m
    sim = _load(spec, layer_path, theta_deg, threads)
    sim.max_overlap = SHOT_MAX_OVERLAP
    s = sim.state
    peak = [0.0]  # the largest overlap / d seen after the creep
    # 1. creep at the angle
    run_pour(sim, PourStage(ke_threshold_J=1e-30, max_time_s=creep_s, min_time_s=creep_s))
    ok = sim.move
    centre = np.array([0.5 * spec.length_d * d, 0.5 * spec.width_d * d])
    top = float(np.quantile(s.x[ok, 2] + s.r[ok], 0.98))
    z_lim = d + 1.5 * d  # glued beads' tops + 1.5 d
    rec_t, rec_a = [], []
    hit = {"t": None, "v": None, "v_last": None}  # the projectile's first contact
    # the layer's mean downslope position every ~1 ms after the projectile is added (its
    # motion against time: what a sliding block's displacement is compared with)
    motion = {"every": max(1, int(round(1e-3 / sim.dt))), "t": [], "x": [], "on": False}

    def probe(sm):
        st = sm.state
        is_p = st.kind == PROJECTILE
        mv = sm.move & ~is_p
        dx = st.x[:, 0] - centre[0]
        dy = st.x[:, 1] - centre[1]
        sel = mv & (dx * dx + dy * dy < (2 * d) ** 2) & (st.x[:, 2] < z_lim)
        rec_t.append(st.t)
        rec_a.append(float(np.mean(sm.f[sel, 2] / st.m[sel])) if sel.any() else 0.0)
        peak[0] = max(peak[0], float(sm.maxov.max()))
        if motion["on"] and st.step % motion["every"] == 0:
            motion["t"].append(st.t)
            motion["x"].append(float(st.x[mv & (st.kind == 0), 0].mean()))
        if hit["t"] is None and is_p.any():
            ip = int(np.flatnonzero(is_p)[0])
            if np.any(sm.f[ip] != 0.0):  # a contact force: the impact, at the last step's speed
                hit.update(t=st.t, v=-hit["v_last"])
            else:
                hit["v_last"] = float(st.v[ip, 2])
        return False

    # 2. the baseline, recorded again after a longer hold until it is quiet
    rp = 0.5 * projectile_d * d
    n_pre = int(round(pre_s / sim.dt))
    hold = creep_s
    rng = sensor_rng(*sensor_key) if sensor is not None else None

    def record(ts, acc):
        if sensor is None:
            return lab_record(ts, acc, 2 * rp, rate_hz)
        return sensor_record(np.asarray(ts) * lab_time_scale(2 * rp), acc, sensor, rng)

    while True:
        rec_t.clear()
        rec_a.clear()
        sim.run(n_pre, probe, 1)
        departure = baseline_departure(record(rec_t, rec_a)[1])
        quiet = departure <= quiet_sigma
        if quiet or hold + pre_s > max_hold_s * (1 + 1e-9):
            break
        hold += pre_s
    # 3. the projectile, just above the layer's top over the centre, falling at speed
    order = np.argsort(s.ids)
    x_before = s.x[order].copy()
    mp = projectile_mass_kg if projectile_mass_kg is not None else spec.mass_kg * projectile_d**3
    # the projectile, also in a control (speed 0: the same projectile placed at rest, so
    # that a control differs from a shot in the speed alone); the layer's springs, bridges
    # and forces kept (Simulation.add_particle): the projectile is all a shot adds
    # it starts 1e-4 d above the grain it would first touch falling along the axis, so that
    # it hits at the speed given (before, it started above the highest grain within rp + d/2
    # of the axis, up to ~0.3 d too high: a slow shot fell that far and hit at ~0.2 m/s)
    z_touch = touch_height(s.x, s.r, ok, centre, rp)
    z0 = z_touch + 1e-4 * d if z_touch is not None else top + rp
    sim.add_particle([centre[0], centre[1], z0], [0.0, 0.0, -speed_mps], rp, mp, PROJECTILE)
    hit["v_last"] = -speed_mps
    n_after = int(round(after_s / sim.dt))
    t_imp = s.t
    x_mean0 = float(s.x[sim.move & (s.kind == 0), 0].mean())
    motion["on"] = True
    sim.run(n_after, probe, 1)
    order = np.argsort(s.ids)
    x_after = s.x[order]
    n0 = len(x_before)  # the projectile has the largest id: the last row
    layer = s.kind[order][:n0] == 0
    disp = float(np.mean(x_after[:n0][layer, 0] - x_before[layer, 0]))
    outcome = "collapse" if disp > collapse_d * d else "crater"
    t = np.asarray(rec_t) - t_imp
    a = np.asarray(rec_a)
    t_lab, a_lab = record(t, a)
    base = float(np.mean(a[t <= 0]))  # the layer's weight on the base: ~ g cos(theta)
    meta = {"theta_deg": theta_deg, "speed_mps": speed_mps, "outcome": outcome,
            "mean_downslope_d": disp / d, "collapse_d": collapse_d, "after_s": after_s,
            "creep_s": creep_s, "pre_s": pre_s, "dt_s": sim.dt, "W": spec.W,
            "hold_s": hold, "max_hold_s": max_hold_s, "baseline_quiet": bool(quiet),
            "baseline_departure_sigma": departure, "quiet_sigma": quiet_sigma,
            "projectile_d_m": 2 * rp, "projectile_mass_kg": mp,
            "spec": spec.to_dict(), "baseline_dem_mps2": base,
            "max_overlap_d": peak[0], "max_overlap_limit_d": SHOT_MAX_OVERLAP,
            "alpha_peak_dem_mps2": float(np.max(np.abs(a[t > 0] - base))),
            "control": speed_mps == 0,
            "impact_speed_mps": hit["v"], "impact_after_s": None if hit["t"] is None
            else hit["t"] - t_imp,
            "sensor": sensor.to_dict() if sensor is not None else None,
            "contact_time_lab_s": projectile_contact_time(spec, mp) * lab_time_scale(2 * rp)}
    atomic_savez(out_path, meta=np.array(json.dumps(meta, default=float)), t_s=t, accel_mps2=a,
                 t_lab_s=t_lab, accel_lab_mps2=a_lab,
                 motion_t_s=np.asarray(motion["t"]) - t_imp,
                 motion_downslope_m=np.asarray(motion["x"]) - x_mean0,
                 x_before=x_before, x_after=x_after, kind=s.kind[order])
    return meta


def projectile_contact_time(spec: LayerSpec, projectile_mass_kg: float) -> float:
    """Duration of one collision of the projectile with a mean grain [s of DEM time]: the
    damped linear spring's t_c = pi / sqrt(k/m* - (eta / 2 m*)^2), m* = m_p m_g / (m_p + m_g)
    (dem.contact.hooke_contact_time). The time scale of the impact's pulse; the campaign sets
    labkit's pulse and search windows from it."""
    from ..contact import hooke_contact_time

    m_star = projectile_mass_kg * spec.mass_kg / (projectile_mass_kg + spec.mass_kg)
    return hooke_contact_time(spec.kn_Npm, m_star, spec.restitution)


def lab_record(t_dem, accel, projectile_d_m: float, rate_hz: float = LAB_RATE_HZ):
    """The accelerometer's record on the lab's clock: (time [s], acceleration [m/s2]) at
    ``rate_hz`` of scaled time t_lab = t_dem sqrt(D_lab / D_dem), linearly interpolated."""
    ts = np.asarray(t_dem) * lab_time_scale(projectile_d_m)
    grid = np.arange(ts[0], ts[-1], 1.0 / rate_hz)
    return grid, np.interp(grid, ts, np.asarray(accel))

