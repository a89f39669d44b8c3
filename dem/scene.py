"""Scenes: a TOML file loaded into frozen dataclasses, validated with messages that name the key.

SI units throughout. A scene declares what the physics is; nothing else runs::

    [particles]
    diameter_m = 0.01          # mean diameter
    dispersion = 0.0           # relative half-width of a uniform size distribution
    density_kgpm3 = 1909.86    # or mass_kg = 1e-3 (of a mean-size particle)
    count = 2000
    seed = 1

    [gravity]
    vector_mps2 = [0.0, 0.0, -9.80665]

    [contact]                   # particle-particle and particle-wall
    law = "hooke"               # or "hertz"
    stiffness_Npm = 2e7         # hooke: k_n
    # youngs_modulus_Pa = 7e10  # hertz
    # poisson_ratio = 0.25      # hertz
    restitution = 0.9

    [friction]                  # optional; absent: frictionless (no tangential code at all)
    mu_pp = 0.5
    mu_pw = 0.5
    tangential_stiffness_ratio = 0.2857   # k_t / k_n (hooke), default 2/7

    [cohesion]                  # optional; absent: no extended search range
    surface_tension_Npm = 0.072
    contact_angle_deg = 0.0
    bridge_volume_m3 = 1e-9     # dem.wetlayer.wet.bridge_volume(W, ...) from a water content
    walls = true                # bridges to the walls too
    formation = "reach"         # or "contact": a bridge forms on contact, breaks beyond rupture

    [[walls]]
    type = "plane"              # point_m, normal (into the domain)
    point_m = [0, 0, 0]
    normal = [0, 0, 1]
    [[walls]]
    type = "cylinder"           # vertical, axis through (0, 0)
    radius_m = 0.08
    # [[walls]] type = "box", lower_m = [...], upper_m = [...], roofless = true

    [domain]
    top_m = 0.5                 # particles above leave through the open top (counted)

    [time]
    dt_fraction = 0.02          # dt = fraction x contact time at max_speed_mps
    max_speed_mps = 40.0
    # dt_s = 3e-7               # or a fixed step

    [[stages]]
    kind = "pour"
    ke_threshold_J = 1e-9       # settled when kinetic energy per particle falls below
    max_time_s = 2.0
    [[stages]]
    kind = "impact"
    diameter_m = 0.01
    mass_kg = 1e-3
    position_m = [0, 0, "surface+0.6d"]  # or a number; the surface is found from the bed
    velocity_mps = [0, 0, -40]
    duration_s = 1.5e-3

    [[stages]]
    kind = "tilt"               # gravity turns about y until the layer slips
    start_deg = 10.0
    rate_deg_per_s = 10.0
    max_deg = 90.0
    slip_displacement_d = 0.5

    [rough_base]                # optional: glued beads on the floor (fixed particles)
    diameter_m = 0.01
    spacing = 1.2               # lattice spacing [diameters]
    jitter = 0.1                # random shift in x, y [diameters]
    # region_m = [x0, x1, y0, y1] # where the beads lie (default: the box's floor)

    [probes.binned_peak]        # optional probes; undeclared ones cost nothing
    every = 10
    r_bins = 20
    z_bins = 11
    [probes.energy]
    every = 100
    [probes.snapshots]
    every = 1000
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SceneError", "Particles", "ContactLaw", "Friction", "Cohesion", "Wall", "TimeStep",
           "PourStage", "ImpactStage", "TiltStage", "RoughBase", "BinnedPeakProbe", "EnergyProbe",
           "SnapshotProbe",
           "Scene", "load_scene", "parse_scene", "STANDARD_GRAVITY_MPS2"]

from scipy.constants import g as STANDARD_GRAVITY_MPS2  # noqa: E402


class SceneError(ValueError):
    """A scene file breaks a rule; the message names the file and the key."""


def _req(d: dict, key: str, where: str, kind=float, positive=False, nonneg=False):
    if key not in d:
        raise SceneError(f"{where}.{key}: required")
    return _val(d[key], f"{where}.{key}", kind, positive, nonneg)


def _val(v, where, kind=float, positive=False, nonneg=False):
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise SceneError(f"{where}: expected a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise SceneError(f"{where}: expected a finite number, got {v!r}")
        if positive and not v > 0:
            raise SceneError(f"{where}: expected > 0, got {v!r}")
        if nonneg and not v >= 0:
            raise SceneError(f"{where}: expected >= 0, got {v!r}")
        return v
    if kind is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise SceneError(f"{where}: expected an integer, got {v!r}")
        if positive and not v > 0:
            raise SceneError(f"{where}: expected > 0, got {v!r}")
        return v
    if kind is str:
        if not isinstance(v, str):
            raise SceneError(f"{where}: expected a string, got {v!r}")
        return v
    raise TypeError(kind)


def _vec3(v, where):
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise SceneError(f"{where}: expected a list of 3 numbers, got {v!r}")
    return tuple(_val(x, f"{where}[{i}]") for i, x in enumerate(v))


def _only(d: dict, allowed: set, where: str):
    extra = set(d) - allowed
    if extra:
        raise SceneError(f"{where}: unknown key(s) {sorted(extra)}; allowed: {sorted(allowed)}")


@dataclass(frozen=True)
class Particles:
    """Bed particles. diameter_m [m], density_kgpm3 [kg/m3], dispersion [-] (uniform +/-)."""

    diameter_m: float
    density_kgpm3: float
    count: int
    seed: int = 0
    dispersion: float = 0.0

    @property
    def mean_mass_kg(self) -> float:
        return self.density_kgpm3 * math.pi / 6 * self.diameter_m**3


@dataclass(frozen=True)
class ContactLaw:
    """Normal contact law, particle-particle and particle-wall.

    law 'hooke': F = k_n delta + eta v_n, stiffness_Npm [N/m]; 'hertz':
    F = 4/3 E* sqrt(R*) delta^(3/2) + damping, youngs_modulus_Pa [Pa], poisson_ratio [-].
    restitution [-] in (0, 1].
    """

    law: str
    restitution: float
    stiffness_Npm: float = float("nan")
    youngs_modulus_Pa: float = float("nan")
    poisson_ratio: float = float("nan")


@dataclass(frozen=True)
class Friction:
    """Coulomb friction with a Cundall-Strack tangential spring (contact history)."""

    mu_pp: float
    mu_pw: float
    tangential_stiffness_ratio: float = 2.0 / 7.0


@dataclass(frozen=True)
class Cohesion:
    """Capillary liquid bridges in the pendular regime: between particles, the Willett et al.
    (2000) force; between a particle and a wall, the sphere-plate form (Rabinovich et al.
    2005); both break at the Lian et al. (1993) rupture distance (dem.contact).

    surface_tension_Npm [N/m], contact_angle_deg [deg], bridge_volume_m3 [m3] (one volume for
    every bridge: dem.wetlayer.wet.bridge_volume maps a water content to it); rupture_distance_m =
    (1 + theta / 2) V^(1/3) unless given; walls: bridges to the walls too (default true).
    formation: "reach" (default): a bridge acts whenever the gap is below the rupture
    distance, whether or not the grains ever touched; "contact": a bridge forms when two
    grains touch and breaks when they part beyond the rupture distance (Lian et al. 1993; the
    hysteresis of a real bridge; needs friction: the bridges' state is kept with the springs).
    The bridges to the walls act within reach in both. A bridge keeps its volume (no
    redistribution of liquid).
    """

    surface_tension_Npm: float
    contact_angle_deg: float
    bridge_volume_m3: float
    rupture_distance_m: float
    walls: bool = True
    formation: str = "reach"

    @property
    def contact_angle_rad(self) -> float:
        return math.radians(self.contact_angle_deg)


@dataclass(frozen=True)
class Wall:
    """A wall: 'plane' (point_m, normal into the domain), 'cylinder' (vertical, radius_m, axis
    through the origin, particles inside), 'box' (lower_m, upper_m; roofless drops the top)."""

    type: str
    point_m: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    radius_m: float = float("nan")
    lower_m: tuple = (0.0, 0.0, 0.0)
    upper_m: tuple = (0.0, 0.0, 0.0)
    roofless: bool = True


@dataclass(frozen=True)
class TimeStep:
    """dt_s [s] fixed, or dt_fraction [-] of the contact time at max_speed_mps [m/s]."""

    dt_fraction: float = 0.02
    max_speed_mps: float = 1.0
    dt_s: float | None = None


@dataclass(frozen=True)
class PourStage:
    """Place the particles without overlap in a column above the container (O(N) lattice with
    jitter), let them fall and settle until kinetic energy per particle < ke_threshold_J [J]."""

    kind: str = "pour"
    ke_threshold_J: float = 1e-8
    max_time_s: float = 2.0
    min_time_s: float = 0.0
    spacing: float = 1.1  # lattice spacing in units of the largest diameter
    relax_damping_kgps: float = 0.0  # viscous drag to the ground during the stage [kg/s]


@dataclass(frozen=True)
class ImpactStage:
    """Add a projectile and run for duration_s [s]. position_m: numbers, or for z the string
    'surface+X' (X in m) or 'surface+Xd' (X projectile diameters) above the bed surface."""

    kind: str = "impact"
    diameter_m: float = 0.01
    mass_kg: float = 1e-3
    position_m: tuple = (0.0, 0.0, "surface+0.6d")
    velocity_mps: tuple = (0.0, 0.0, -40.0)
    duration_s: float = 1.5e-3


@dataclass(frozen=True)
class RoughBase:
    """Glued beads on the floor (fixed particles, dem.state.FIXED): a square lattice of
    spheres of ``diameter_m`` [m] at ``spacing`` diameters, resting on the floor, each moved by
    up to ``jitter`` diameters in x and y (seeded by ``seed``; at most (spacing - 1) / 2, so the
    beads never overlap); the lab's container base is
    roughened this way. They touch the grains with the scene's contact law, friction and
    bridges, and never move."""

    diameter_m: float
    spacing: float = 1.2
    jitter: float = 0.1
    seed: int = 0
    region_m: tuple | None = None  # (x0, x1, y0, y1) [m]: where the beads lie (default: the box)


@dataclass(frozen=True)
class TiltStage:
    """Tilt the layer: gravity turns about the y axis from ``start_deg`` at ``rate_deg_per_s``
    [deg/s] (so +x points downslope) until the layer slips (the mean downslope displacement of
    the moving grains exceeds ``slip_displacement_d`` grain diameters) or ``max_deg`` is
    reached. The scene's own gravity gives its magnitude; theta = 0 is that gravity."""

    kind: str = "tilt"
    start_deg: float = 0.0
    rate_deg_per_s: float = 10.0
    max_deg: float = 90.0
    slip_displacement_d: float = 0.5
    every_s: float = 1e-3  # gravity and the displacement are updated this often [s]


@dataclass(frozen=True)
class BinnedPeakProbe:
    """Cylindrical bins around the vertical axis through axis_m (default: the impact point):
    r bins of r_width_m (default: particle diameter), z bins of z_width_m (default 2 d) down
    from the bed surface. Per bin: particle-averaged vertical contact acceleration (gravity
    excluded) sampled every ``every`` steps; its running max (downwards, and upwards) and time."""

    every: int = 10
    r_bins: int = 20
    z_bins: int = 11
    r_width_m: float | None = None
    z_width_m: float | None = None
    axis_series: bool = True


@dataclass(frozen=True)
class EnergyProbe:
    """Kinetic, elastic and dissipated energy every ``every`` steps."""

    every: int = 100


@dataclass(frozen=True)
class SnapshotProbe:
    """Positions every ``every`` steps."""

    every: int = 1000


@dataclass(frozen=True)
class Scene:
    particles: Particles
    contact: ContactLaw
    walls: tuple
    gravity_mps2: tuple = (0.0, 0.0, -STANDARD_GRAVITY_MPS2)
    friction: Friction | None = None
    cohesion: Cohesion | None = None
    time: TimeStep = TimeStep()
    stages: tuple = ()
    domain_top_m: float = float("inf")
    probes: dict = field(default_factory=dict)
    source: str = ""  # the TOML text
    rough_base: RoughBase | None = None

    @property
    def effects(self) -> dict:
        """What this scene switches on (what the engine compiles and runs)."""
        return {"law": self.contact.law, "friction": self.friction is not None,
                "cohesion": self.cohesion is not None, "rough_base": self.rough_base is not None,
                "gravity": any(g != 0 for g in self.gravity_mps2),
                "walls": [w.type for w in self.walls], "probes": sorted(self.probes)}

    @property
    def hash(self) -> str:
        return hashlib.sha256(self.source.encode()).hexdigest()[:16]


def parse_scene(doc: dict, source: str = "", where: str = "scene") -> Scene:
    """Validate a parsed TOML document into a :class:`Scene`."""
    _only(doc, {"particles", "gravity", "contact", "friction", "cohesion", "walls", "domain",
                "time", "stages", "probes", "scene", "rough_base"}, where)
    p = doc.get("particles")
    if not isinstance(p, dict):
        raise SceneError(f"{where}: [particles] table required")
    _only(p, {"diameter_m", "dispersion", "density_kgpm3", "mass_kg", "count", "seed"},
          "particles")
    d = _req(p, "diameter_m", "particles", positive=True)
    if "density_kgpm3" in p and "mass_kg" in p:
        raise SceneError("particles: give density_kgpm3 or mass_kg, not both")
    if "mass_kg" in p:
        rho = _req(p, "mass_kg", "particles", positive=True) / (math.pi / 6 * d**3)
    else:
        rho = _req(p, "density_kgpm3", "particles", positive=True)
    disp = _val(p.get("dispersion", 0.0), "particles.dispersion", nonneg=True)
    if disp >= 1:
        raise SceneError(f"particles.dispersion: expected < 1, got {disp}")
    particles = Particles(d, rho, _req(p, "count", "particles", int, positive=True),
                          _val(p.get("seed", 0), "particles.seed", int), disp)

    c = doc.get("contact")
    if not isinstance(c, dict):
        raise SceneError(f"{where}: [contact] table required")
    _only(c, {"law", "stiffness_Npm", "youngs_modulus_Pa", "poisson_ratio", "restitution"},
          "contact")
    law = _req(c, "law", "contact", str)
    e = _req(c, "restitution", "contact", positive=True)
    if e > 1:
        raise SceneError(f"contact.restitution: expected in (0, 1], got {e}")
    if law == "hooke":
        contact = ContactLaw("hooke", e, stiffness_Npm=_req(c, "stiffness_Npm", "contact",
                                                            positive=True))
    elif law == "hertz":
        nu = _req(c, "poisson_ratio", "contact")
        if not -1 < nu < 0.5:
            raise SceneError(f"contact.poisson_ratio: expected in (-1, 0.5), got {nu}")
        contact = ContactLaw("hertz", e, youngs_modulus_Pa=_req(c, "youngs_modulus_Pa",
                                                                "contact", positive=True),
                             poisson_ratio=nu)
    else:
        raise SceneError(f"contact.law: expected 'hooke' or 'hertz', got {law!r}")

    friction = None
    if "friction" in doc:
        f = doc["friction"]
        _only(f, {"mu_pp", "mu_pw", "tangential_stiffness_ratio"}, "friction")
        friction = Friction(_req(f, "mu_pp", "friction", nonneg=True),
                            _val(f.get("mu_pw", f.get("mu_pp")), "friction.mu_pw", nonneg=True),
                            _val(f.get("tangential_stiffness_ratio", 2 / 7),
                                 "friction.tangential_stiffness_ratio", positive=True))
    cohesion = None
    if "cohesion" in doc:
        h = doc["cohesion"]
        _only(h, {"surface_tension_Npm", "contact_angle_deg", "bridge_volume_m3",
                  "rupture_distance_m", "walls", "formation"}, "cohesion")
        gam = _req(h, "surface_tension_Npm", "cohesion", positive=True)
        ang = _val(h.get("contact_angle_deg", 0.0), "cohesion.contact_angle_deg", nonneg=True)
        if ang >= 90:
            raise SceneError(f"cohesion.contact_angle_deg: expected < 90, got {ang}")
        vol = _req(h, "bridge_volume_m3", "cohesion", positive=True)
        rup = h.get("rupture_distance_m")
        rup = (1 + math.radians(ang) / 2) * vol ** (1 / 3) if rup is None else \
            _val(rup, "cohesion.rupture_distance_m", positive=True)
        to_walls = h.get("walls", True)
        if not isinstance(to_walls, bool):
            raise SceneError(f"cohesion.walls: expected true or false, got {to_walls!r}")
        formation = h.get("formation", "reach")
        if formation not in ("reach", "contact"):
            raise SceneError(f"cohesion.formation: expected 'reach' or 'contact', got "
                             f"{formation!r}")
        if formation == "contact" and "friction" not in doc:
            raise SceneError("cohesion.formation = 'contact' needs [friction] (the bridges' "
                             "state is kept with the contact springs)")
        cohesion = Cohesion(gam, ang, vol, rup, to_walls, formation)

    walls = []
    for i, w in enumerate(doc.get("walls", [])):
        wh = f"walls[{i}]"
        t = _req(w, "type", wh, str)
        if t == "plane":
            _only(w, {"type", "point_m", "normal"}, wh)
            n = _vec3(w.get("normal", [0, 0, 1]), f"{wh}.normal")
            norm = math.sqrt(sum(x * x for x in n))
            if norm == 0:
                raise SceneError(f"{wh}.normal: expected a non-zero vector")
            walls.append(Wall("plane", point_m=_vec3(w.get("point_m", [0, 0, 0]), f"{wh}.point_m"),
                              normal=tuple(x / norm for x in n)))
        elif t == "cylinder":
            _only(w, {"type", "radius_m"}, wh)
            walls.append(Wall("cylinder", radius_m=_req(w, "radius_m", wh, positive=True)))
        elif t == "box":
            _only(w, {"type", "lower_m", "upper_m", "roofless"}, wh)
            lo, hi = _vec3(w.get("lower_m"), f"{wh}.lower_m"), _vec3(w.get("upper_m"), f"{wh}.upper_m")
            if not all(b > a for a, b in zip(lo, hi, strict=True)):
                raise SceneError(f"{wh}: expected upper_m > lower_m in every coordinate")
            walls.append(Wall("box", lower_m=lo, upper_m=hi,
                              roofless=bool(w.get("roofless", True))))
        else:
            raise SceneError(f"{wh}.type: expected 'plane', 'cylinder' or 'box', got {t!r}")

    gravity = (0.0, 0.0, -STANDARD_GRAVITY_MPS2)
    if "gravity" in doc:
        _only(doc["gravity"], {"vector_mps2"}, "gravity")
        gravity = _vec3(doc["gravity"].get("vector_mps2"), "gravity.vector_mps2")

    ts = doc.get("time", {})
    _only(ts, {"dt_fraction", "max_speed_mps", "dt_s"}, "time")
    time = TimeStep(_val(ts.get("dt_fraction", 0.02), "time.dt_fraction", positive=True),
                    _val(ts.get("max_speed_mps", 1.0), "time.max_speed_mps", positive=True),
                    None if "dt_s" not in ts else _val(ts["dt_s"], "time.dt_s", positive=True))
    if time.dt_fraction > 0.2:
        raise SceneError(f"time.dt_fraction: {time.dt_fraction} resolves a contact with fewer "
                         "than 5 steps; expected <= 0.2")

    stages = []
    for i, s in enumerate(doc.get("stages", [])):
        sh = f"stages[{i}]"
        kind = _req(s, "kind", sh, str)
        if kind == "pour":
            _only(s, {"kind", "ke_threshold_J", "max_time_s", "min_time_s", "spacing",
                      "relax_damping_kgps"}, sh)
            stages.append(PourStage(
                ke_threshold_J=_val(s.get("ke_threshold_J", 1e-8), f"{sh}.ke_threshold_J", positive=True),
                max_time_s=_val(s.get("max_time_s", 2.0), f"{sh}.max_time_s", positive=True),
                min_time_s=_val(s.get("min_time_s", 0.0), f"{sh}.min_time_s", nonneg=True),
                spacing=_val(s.get("spacing", 1.1), f"{sh}.spacing", positive=True),
                relax_damping_kgps=_val(s.get("relax_damping_kgps", 0.0),
                                        f"{sh}.relax_damping_kgps", nonneg=True)))
            if stages[-1].spacing < 1.0:
                raise SceneError(f"{sh}.spacing: expected >= 1 (no overlap at placement)")
        elif kind == "impact":
            _only(s, {"kind", "diameter_m", "mass_kg", "position_m", "velocity_mps", "duration_s"}, sh)
            pos = s.get("position_m", [0.0, 0.0, "surface+0.6d"])
            if not isinstance(pos, list) or len(pos) != 3:
                raise SceneError(f"{sh}.position_m: expected [x, y, z]")
            px, py = _val(pos[0], f"{sh}.position_m[0]"), _val(pos[1], f"{sh}.position_m[1]")
            pz = pos[2]
            if isinstance(pz, str):
                if not pz.startswith("surface"):
                    raise SceneError(f"{sh}.position_m[2]: expected a number or 'surface+X[d]'")
                _surface_offset(pz, 1.0, f"{sh}.position_m[2]")
            else:
                pz = _val(pz, f"{sh}.position_m[2]")
            stages.append(ImpactStage(
                diameter_m=_val(s.get("diameter_m", particles.diameter_m), f"{sh}.diameter_m", positive=True),
                mass_kg=_val(s.get("mass_kg", particles.mean_mass_kg), f"{sh}.mass_kg", positive=True),
                position_m=(px, py, pz),
                velocity_mps=_vec3(s.get("velocity_mps", [0, 0, -40]), f"{sh}.velocity_mps"),
                duration_s=_req(s, "duration_s", sh, positive=True)))
        elif kind == "tilt":
            _only(s, {"kind", "start_deg", "rate_deg_per_s", "max_deg", "slip_displacement_d",
                      "every_s"}, sh)
            t = TiltStage(
                start_deg=_val(s.get("start_deg", 0.0), f"{sh}.start_deg", nonneg=True),
                rate_deg_per_s=_val(s.get("rate_deg_per_s", 10.0), f"{sh}.rate_deg_per_s",
                                    positive=True),
                max_deg=_val(s.get("max_deg", 90.0), f"{sh}.max_deg", positive=True),
                slip_displacement_d=_val(s.get("slip_displacement_d", 0.5),
                                         f"{sh}.slip_displacement_d", positive=True),
                every_s=_val(s.get("every_s", 1e-3), f"{sh}.every_s", positive=True))
            if not t.start_deg < t.max_deg <= 180:
                raise SceneError(f"{sh}: expected start_deg < max_deg <= 180")
            stages.append(t)
        else:
            raise SceneError(f"{sh}.kind: expected 'pour', 'impact' or 'tilt', got {kind!r}")

    dom = doc.get("domain", {})
    _only(dom, {"top_m"}, "domain")
    top = _val(dom.get("top_m", float("inf")) if dom.get("top_m") is not None else float("inf"),
               "domain.top_m") if "top_m" in dom else float("inf")

    probes = {}
    pr = doc.get("probes", {})
    _only(pr, {"binned_peak", "energy", "snapshots"}, "probes")
    if "binned_peak" in pr:
        b = pr["binned_peak"]
        _only(b, {"every", "r_bins", "z_bins", "r_width_m", "z_width_m", "axis_series"},
              "probes.binned_peak")
        probes["binned_peak"] = BinnedPeakProbe(
            _val(b.get("every", 10), "probes.binned_peak.every", int, positive=True),
            _val(b.get("r_bins", 20), "probes.binned_peak.r_bins", int, positive=True),
            _val(b.get("z_bins", 11), "probes.binned_peak.z_bins", int, positive=True),
            None if "r_width_m" not in b else _val(b["r_width_m"], "probes.binned_peak.r_width_m", positive=True),
            None if "z_width_m" not in b else _val(b["z_width_m"], "probes.binned_peak.z_width_m", positive=True),
            bool(b.get("axis_series", True)))
    if "energy" in pr:
        _only(pr["energy"], {"every"}, "probes.energy")
        probes["energy"] = EnergyProbe(_val(pr["energy"].get("every", 100), "probes.energy.every",
                                            int, positive=True))
    if "snapshots" in pr:
        _only(pr["snapshots"], {"every"}, "probes.snapshots")
        probes["snapshots"] = SnapshotProbe(_val(pr["snapshots"].get("every", 1000),
                                                 "probes.snapshots.every", int, positive=True))
    rough = None
    if "rough_base" in doc:
        rb = doc["rough_base"]
        _only(rb, {"diameter_m", "spacing", "jitter", "seed", "region_m"}, "rough_base")
        region = rb.get("region_m")
        if region is not None:
            if not isinstance(region, list) or len(region) != 4:
                raise SceneError("rough_base.region_m: expected [x0, x1, y0, y1]")
            region = tuple(_val(v, f"rough_base.region_m[{k}]") for k, v in enumerate(region))
            if not (region[1] > region[0] and region[3] > region[2]):
                raise SceneError("rough_base.region_m: expected x1 > x0 and y1 > y0")
        rough = RoughBase(_val(rb.get("diameter_m", d), "rough_base.diameter_m", positive=True),
                          _val(rb.get("spacing", 1.2), "rough_base.spacing", positive=True),
                          _val(rb.get("jitter", 0.1), "rough_base.jitter", nonneg=True),
                          _val(rb.get("seed", particles.seed), "rough_base.seed", int), region)
        if rough.spacing < 1.0:
            raise SceneError("rough_base.spacing: expected >= 1 (the beads must not overlap)")
    return Scene(particles, contact, tuple(walls), gravity, friction, cohesion, time,
                 tuple(stages), top, probes, source, rough)


def _surface_offset(spec: str, projectile_d: float, where: str = "position_m[2]") -> float:
    """'surface+0.6d' -> 0.6 projectile_d; 'surface+0.005' -> 0.005 [m]."""
    rest = spec[len("surface"):].strip()
    if rest == "":
        return 0.0
    try:
        if rest.endswith("d"):
            return float(rest[:-1]) * projectile_d
        return float(rest)
    except ValueError:
        raise SceneError(f"{where}: cannot read {spec!r}; expected 'surface+X' or "
                         "'surface+Xd'") from None


def load_scene(path) -> Scene:
    """Read and validate a scene TOML file; errors name the file and the key."""
    path = Path(path)
    try:
        text = path.read_text("utf-8")
    except FileNotFoundError:
        raise SceneError(f"{path}: file not found") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: not valid TOML: {exc}") from None
    try:
        return parse_scene(doc, text)
    except SceneError as exc:
        raise SceneError(f"{path}: {exc}") from None
