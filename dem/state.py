"""Particle state: positions, velocities, spins, radii, masses, identities and kinds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["State", "BED", "PROJECTILE", "FIXED"]


BED = 0
PROJECTILE = 1
#: A fixed particle: a glued bead of a rough wall or base. It takes part in every contact
#: (normal, friction, bridges) but is never integrated: it keeps its position and zero velocity.
FIXED = 2


@dataclass
class State:
    """Particle state. Shapes: x, v, w (N, 3) [m, m/s, rad/s]; r, m (N,) [m, kg]; ids (N,)
    int64; kind (N,) int8 (0 bed, 1 projectile, 2 fixed); active (N,) bool."""

    x: np.ndarray
    v: np.ndarray
    r: np.ndarray
    m: np.ndarray
    ids: np.ndarray
    kind: np.ndarray
    active: np.ndarray
    w: np.ndarray
    t: float = 0.0
    step: int = 0
    escaped: int = 0
    escaped_energy_J: float = 0.0

    @classmethod
    def new(cls, x, r, m, v=None, kind=None):
        n = len(r)
        return cls(np.ascontiguousarray(x, float), np.zeros((n, 3)) if v is None else
                   np.ascontiguousarray(v, float), np.ascontiguousarray(r, float),
                   np.ascontiguousarray(m, float), np.arange(n, dtype=np.int64),
                   np.zeros(n, np.int8) if kind is None else np.asarray(kind, np.int8),
                   np.ones(n, bool), np.zeros((n, 3)))

    @property
    def n(self) -> int:
        return len(self.r)

    def append(self, x, v, r, m, kind):
        """Add one particle (e.g. the projectile); returns its index."""
        self.x = np.vstack([self.x, np.asarray(x, float)[None]])
        self.v = np.vstack([self.v, np.asarray(v, float)[None]])
        self.w = np.vstack([self.w, np.zeros((1, 3))])
        self.r = np.append(self.r, r)
        self.m = np.append(self.m, m)
        self.ids = np.append(self.ids, self.ids.max() + 1 if len(self.ids) else 0)
        self.kind = np.append(self.kind, np.int8(kind))
        self.active = np.append(self.active, True)
        return self.n - 1
