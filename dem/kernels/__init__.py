"""Private numba kernels on plain arrays, one concern a module (after jax-md's space /
partition / energy / simulate):

- :mod:`.cells`: cell list, Verlet neighbour list, half list, spring carry-over, pair geometry;
- :mod:`.laws`: per-contact normal and tangential laws on scalars;
- :mod:`.pairs`: normal contact forces (full list; half list, fused with walls and kick);
- :mod:`.friction`: Cundall-Strack friction (forces and torques; the half-list pass in blocks
  of contacts whose arithmetic is one vectorised loop, and its row-by-row reference);
- :mod:`.capillary`: liquid bridges;
- :mod:`.walls`: particle-wall contacts;
- :mod:`.integrate`: velocity-Verlet kicks and drift, the periodic scan;
- :mod:`.probes`: binned contact acceleration, elastic energy;
- :mod:`.prefetch`: software prefetch (a numba intrinsic) for the friction pass.

This package re-exports every kernel, so ``from dem import kernels as K; K._kick(...)`` names
any of them. Nothing here imports from the package but its numba configuration; every parameter
arrives as an array or a scalar. The engine picks which kernels a scene needs: a frictionless
scene never calls the tangential kernels, a scene without cohesion never the capillary one.

Shapes: x, v, f, w (angular velocity), tq (torque): (N, 3) float64; r (radius), m (mass),
inv_m, inv_I: (N,); active: (N,) bool (False once a particle left through the open top).
The neighbour list is full (each pair in both rows) in CSR form, start (N+1,), nbr (M,). Where
the full-list kernels use it (no reordering by cell) or springs are carried over, each row is
sorted by the neighbours' ids, so every particle's force is summed by one thread in a fixed
order: results of the full-list kernels do not depend on the thread count or on when the list
was rebuilt; otherwise rows are in memory order. With particles sorted by cell (the engine's
default) the contact, friction and capillary forces come from a half list derived from it
(each pair once; see "half list" below), whose results do not depend on the thread count
either; the full-list kernels are the fallback without reordering and the reference the
half-list ones are tested against.
Law codes: 0 hooke, 1 hertz (see :mod:`dem.contact` for the equations).
"""

from .capillary import (  # noqa: F401
    _capillary_forces,
    _capillary_forces_half,
    _capillary_wall_one,
    _capillary_walls,
    _half_rows_capillary,
)
from .cells import (  # noqa: F401
    _U,
    WORK_PER_CONTACT,
    _build_cells,
    _build_neighbors,
    _cell_index,
    _cell_of,
    _collect,
    _find,
    _geo_normal,
    _half_list,
    _half_to_full_hist,
    _minor_axis,
    _pair_geometry,
    _remap_history,
)
from .friction import (  # noqa: F401
    _block_bridges,
    _block_contacts,
    _block_scratch,
    _half_rows_friction,
    _half_rows_friction_blocked,
    _pair_forces_friction,
    _pair_forces_half_friction,
    _pair_forces_half_friction_rows,
)
from .integrate import (  # noqa: F401
    _kick,
    _kick_drift,
    _kick_one,
    _kick_rot,
    _kick_rot_one,
    _scan,
)
from .laws import (  # noqa: F401
    _capillary_pair,
    _capillary_plane,
    _half_normal,
    _normal_force,
    _normal_stiffness,
    _tangential,
)
from .pairs import (  # noqa: F401
    _finish_chunk,
    _half_rows,
    _pair_forces_frictionless,
    _pair_forces_half,
)
from .probes import (  # noqa: F401
    _binned_mean_az,
    _elastic_energy,
)
from .walls import (  # noqa: F401
    _wall_contact,
    _wall_forces_friction,
    _wall_forces_frictionless,
    _wall_friction_one,
    _wall_one,
)
