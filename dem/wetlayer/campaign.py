"""A simulated campaign of the experiment: tilt tests and impacts on wet, inclined layers, run as
Dask tasks and written as a campaign folder in the lab's raw-data format, for ``labkit ingest`` and
``labkit report`` unchanged (``dem`` and ``labkit`` meet through these files, not an import).

What it does, per water content W and realisation (seed) of the plan:

1. prepare the layer (:func:`dem.wetlayer.layer.prepare_layer`) and tilt it at ``tilt_rate_deg_per_s``
   until it slips (:func:`dem.wetlayer.layer.tilt_test`): the slip angle is one row of ``theta_m.csv``
   (the lab's tilt test); on the way up, a checkpoint every ``checkpoint_step_deg``;
2. impacts on that layer, each from the checkpoint of an angle ``shot_gap_deg`` to
   ``shot_span_deg`` below the layer's own slip angle (the lab shoots a standing layer), at a
   speed from the plan's law (a gamma distribution: mean ``speed_mean_mps``, relative sd
   ``speed_cv``, redrawn above ``speed_max_mps``; or log-uniform between ``speed_min_mps`` and
   ``speed_max_mps``, optionally ``stratified`` with the angles; or a grid of
   ``grid_gap_deg`` x ``grid_speed_mps``); each one row of ``runs.csv`` and one waveform (the
   base accelerometer through the preset's ``[sensor]``, :mod:`dem.wetlayer.sensor`, on the lab's
   clock, its baseline recorded once the layer is quiet at the angle:
   :func:`dem.wetlayer.layer.impact_shot`) with its outcome (crater / collapse) from the layer's motion;
   ``campaign.toml`` declares labkit's pulse and search windows (``pulse_window_tc`` contact
   times of the projectile on a grain) so that alpha_peak is the impact's;
3. controls (the same projectile placed at rest at the angle of impacts on the same layer,
   from the same checkpoint: they differ from those impacts in the speed alone), DEM-only;
4. a tilt-rate check: the first seed's layer of each W tilted again at
   ``rate_check_deg_per_s`` (the slip angle's dependence on the rate: the quasi-static limit).

The folder: ``campaign.toml``, ``runs.csv``, ``theta_m.csv``, ``waveforms/*.csv`` (what labkit
reads) and ``dem/`` (layers, checkpoints, tilt traces, shots with the grains' positions,
``summary.json`` with every task's outcome, failures included). Each task writes its result
atomically, so a rerun skips the work already done.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
import tomllib
import traceback
from dataclasses import MISSING, asdict, dataclass, fields, replace
from importlib import resources
from pathlib import Path

import numpy as np

from ..files import atomic_json, atomic_write_text
from ..scene import SceneError
from . import wet
from .layer import (
    LAB_RATE_HZ,
    LayerSpec,
    impact_shot,
    lab_time_scale,
    prepare_layer,
    projectile_contact_time,
    tilt_test,
)
from .sensor import SensorModel

__all__ = ["CampaignPlan", "load_campaign_preset", "plan_shots", "run_campaign",
           "CAMPAIGN_PRESETS", "LAB_RATE_HZ"]

CAMPAIGN_PRESETS = ("wet_quick", "wet", "wet_depth")


@dataclass(frozen=True)
class CampaignPlan:
    """What a campaign runs (a preset's [campaign] table; [layer] overrides LayerSpec's
    defaults). Angles [deg], rates [deg/s], speeds [m/s], masses [kg], times [s]."""

    name: str
    W: tuple
    seeds: tuple
    tilt_rate_deg_per_s: float
    tilt_start_deg: float
    checkpoint_step_deg: float
    shots_per_layer: int
    shot_span_deg: float
    shot_gap_deg: float
    speed_mean_mps: float
    speed_cv: float
    speed_max_mps: float
    projectile_d: float
    projectile_mass_kg: float
    after_s: float
    controls_per_layer: int = 1
    rate_check_deg_per_s: float = 0.0
    max_deg: float = 89.0
    seed: int = 0
    smoke_test: bool = False
    #: "gamma" (mean speed_mean_mps, relative sd speed_cv, redrawn above speed_max_mps) or
    #: "loguniform" (between speed_min_mps and speed_max_mps: impact strengths over decades)
    speed_law: str = "gamma"
    speed_min_mps: float = 0.0
    #: shots stratified over the angle window and the speed range (a Latin hypercube) instead
    #: of drawn independently
    stratified: bool = False
    #: a grid of shots instead: every distance below the layer's slip angle [deg] with every
    #: speed [m/s] (shots_per_layer = their product; the angle is the checkpoint nearest)
    grid_gap_deg: tuple = ()
    grid_speed_mps: tuple = ()
    #: labkit's pulse and search windows, in the projectile's contact times on the lab's clock
    #: (dem.wetlayer.layer.projectile_contact_time), written to campaign.toml's [reduction]; 0: none
    pulse_window_tc: float = 0.0
    layer: tuple = ()
    #: the [sensor] table (dem.wetlayer.sensor.SensorModel); empty: the DEM's record without a sensor
    sensor: tuple = ()
    #: a depth study: the preset's [[depth]] tables, each a layer (thickness_d, its base,
    #: its Bond number: [layer] keys) and optionally its own seeds, shots_per_layer and
    #: controls_per_layer; each depth runs as a campaign of its own (:meth:`depth_plans`)
    depths: tuple = ()

    def spec(self, W: float, seed: int) -> LayerSpec:
        return LayerSpec(W=float(W), seed=int(seed), **dict(self.layer))

    def sensor_model(self) -> SensorModel | None:
        return SensorModel.from_dict(dict(self.sensor)) if self.sensor else None

    def contact_time_lab_s(self) -> float:
        """The projectile's contact time with a mean grain on the lab's clock [s]."""
        spec = self.spec(0.0, 0)
        return (projectile_contact_time(spec, self.projectile_mass_kg)
                * lab_time_scale(self.projectile_d * spec.grain_d_m))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["layer"] = dict(self.layer)
        d["sensor"] = dict(self.sensor)
        d["depths"] = [dict(e) for e in self.depths]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> CampaignPlan:
        return cls(**{**d, "layer": tuple(sorted(d["layer"].items())),
                      "sensor": tuple(sorted((d.get("sensor") or {}).items())),
                      "depths": tuple(_depth_items(e) for e in d.get("depths", ())),
                      **{k: tuple(d.get(k, ())) for k in ("W", "seeds", "grid_gap_deg",
                                                           "grid_speed_mps")}})

    def depth_plans(self) -> list[tuple[str, CampaignPlan]]:
        """A depth study's campaigns, one per [[depth]] table, each with its folder's name
        (``depth_<thickness>d``): the plan with that table's [layer] keys over its own and its
        seeds / shots / controls where the table gives them. Empty for a plain campaign."""
        out = []
        for entry in self.depths:
            e = dict(entry)
            camp = {k: e.pop(k) for k in DEPTH_CAMPAIGN_KEYS if k in e}
            if "seeds" in camp:
                camp["seeds"] = tuple(int(v) for v in camp["seeds"])
            sub = replace(self, layer=tuple(sorted({**dict(self.layer), **e}.items())),
                          depths=(), **camp)
            out.append((f"depth_{sub.spec(0.0, 0).thickness_d:g}d", sub))
        return out


#: What a [[depth]] table may set besides [layer] keys.
DEPTH_CAMPAIGN_KEYS = ("seeds", "shots_per_layer", "controls_per_layer")


def _depth_items(entry: dict) -> tuple:
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in entry.items()))


def plan_differences(before: dict, now: dict) -> list[str]:
    """The keys in which a campaign's stored ``plan.json`` (``before``) and a plan's
    ``to_dict()`` (``now``) differ, ``layer.KEY`` for the layer's; a key the stored plan does
    not have yet (written by an earlier version) differs only where ``now`` does not hold its
    default."""
    before = {k: v for k, v in before.items() if k != "preset"}
    now = json.loads(json.dumps(now))  # (tuples as lists, as the file has them)
    defaults = json.loads(json.dumps({f.name: f.default for f in fields(CampaignPlan)
                                      if f.default is not MISSING}, default=list))
    for k, v in defaults.items():
        if k not in before and now.get(k) == v:
            before[k] = v
    keys = [k for k in sorted(set(before) | set(now))
            if k != "layer" and before.get(k) != now.get(k)]
    bl, nl = before.get("layer", {}), now.get("layer", {})
    return keys + [f"layer.{k}" for k in sorted(set(bl) | set(nl)) if bl.get(k) != nl.get(k)]


_LAYER_KEYS = {f.name for f in fields(LayerSpec)} - {"W", "seed", "extra"}


def load_campaign_preset(preset) -> CampaignPlan:
    """A shipped campaign preset (``wet_quick``, ``wet``) or a TOML file with a [campaign] and
    an optional [layer] table. Unknown or missing keys are errors that name them."""
    if str(preset) in CAMPAIGN_PRESETS:
        text = resources.files("dem.presets").joinpath(f"{preset}.toml").read_text("utf-8")
    else:
        text = Path(preset).read_text("utf-8")
    doc = tomllib.loads(text)
    extra = set(doc) - {"campaign", "layer", "sensor", "depth"}
    if extra or "campaign" not in doc:
        raise SceneError(f"{preset}: a campaign preset has a [campaign] table and optionally "
                         f"[layer], [sensor] and [[depth]] tables; found {sorted(doc)}")
    c = dict(doc["campaign"])
    names = {f.name for f in fields(CampaignPlan)} - {"layer", "sensor", "depths"}
    required = {f.name for f in fields(CampaignPlan) if f.default is MISSING}
    bad = set(c) - names
    if bad:
        raise SceneError(f"{preset}: campaign: unknown key(s) {sorted(bad)}; allowed "
                         f"{sorted(names)}")
    missing = required - set(c)
    if missing:
        raise SceneError(f"{preset}: campaign: missing key(s) {sorted(missing)}")
    lay = dict(doc.get("layer", {}))
    bad = set(lay) - _LAYER_KEYS
    if bad:
        raise SceneError(f"{preset}: layer: unknown key(s) {sorted(bad)}; allowed "
                         f"{sorted(_LAYER_KEYS)}")
    c["W"] = tuple(float(w) for w in c["W"])
    c["seeds"] = tuple(int(s) for s in c["seeds"])
    if any(not 0 <= w < 1 for w in c["W"]):
        raise SceneError(f"{preset}: campaign.W must lie in [0, 1); got {c['W']}")
    if not 0 < c["shot_gap_deg"] < c["shot_span_deg"]:
        raise SceneError(f"{preset}: campaign: need 0 < shot_gap_deg < shot_span_deg")
    if c["speed_mean_mps"] >= c["speed_max_mps"] or c["speed_cv"] <= 0:
        raise SceneError(f"{preset}: campaign: need speed_cv > 0 and speed_mean_mps < "
                         "speed_max_mps")
    law = c.get("speed_law", "gamma")
    if law not in ("gamma", "loguniform"):
        raise SceneError(f"{preset}: campaign.speed_law: expected 'gamma' or 'loguniform', got "
                         f"{law!r}")
    if law == "loguniform" and not 0 < c.get("speed_min_mps", 0.0) < c["speed_max_mps"]:
        raise SceneError(f"{preset}: campaign: speed_law = 'loguniform' needs 0 < "
                         "speed_min_mps < speed_max_mps")
    for key in ("grid_gap_deg", "grid_speed_mps"):
        c[key] = tuple(float(v) for v in c.get(key, ()))
    if bool(c["grid_gap_deg"]) != bool(c["grid_speed_mps"]):
        raise SceneError(f"{preset}: campaign: grid_gap_deg and grid_speed_mps go together")
    if c["grid_gap_deg"]:
        n_grid = len(c["grid_gap_deg"]) * len(c["grid_speed_mps"])
        if c["shots_per_layer"] != n_grid:
            raise SceneError(f"{preset}: campaign: a grid of {len(c['grid_gap_deg'])} gaps x "
                             f"{len(c['grid_speed_mps'])} speeds is {n_grid} shots; "
                             f"shots_per_layer is {c['shots_per_layer']}")
        if any(v <= 0 for v in c["grid_speed_mps"]):
            raise SceneError(f"{preset}: campaign.grid_speed_mps: expected speeds > 0")
    sensor = dict(doc.get("sensor", {}))
    try:
        SensorModel.from_dict(sensor or None)
    except (TypeError, ValueError) as exc:
        raise SceneError(f"{preset}: {exc}") from None
    depths = doc.get("depth", [])
    if not isinstance(depths, list):
        raise SceneError(f"{preset}: depth: expected [[depth]] tables (an array of tables)")
    names_seen = set()
    for i, e in enumerate(depths):
        bad = set(e) - _LAYER_KEYS - set(DEPTH_CAMPAIGN_KEYS)
        if bad:
            raise SceneError(f"{preset}: depth {i + 1}: unknown key(s) {sorted(bad)}; allowed "
                             f"{sorted(_LAYER_KEYS | set(DEPTH_CAMPAIGN_KEYS))}")
        if "thickness_d" not in e:
            raise SceneError(f"{preset}: depth {i + 1}: missing key thickness_d")
        if e["thickness_d"] in names_seen:
            raise SceneError(f"{preset}: depth {i + 1}: thickness_d = {e['thickness_d']:g} "
                             "twice (each depth is its own folder)")
        names_seen.add(e["thickness_d"])
    return CampaignPlan(layer=tuple(sorted(lay.items())), sensor=tuple(sorted(sensor.items())),
                        depths=tuple(_depth_items(e) for e in depths), **c)


# ---------------------------------------------------------------------------- tasks

def _layer_dir(out: Path, W: float, seed: int) -> Path:
    return out / "dem" / "layers" / f"W{W:g}_s{seed}"


def layer_task(plan_d: dict, W: float, seed: int, layer_dir: str) -> dict:
    """Prepare one layer and tilt it (checkpoints on the way up); writes ``tilt.json``."""
    import numba

    numba.set_num_threads(1)
    plan = CampaignPlan.from_dict(plan_d)
    spec = plan.spec(W, seed)
    d = Path(layer_dir)
    d.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    layer_path = d / "layer.npz"
    info_path = d / "layer.json"
    if not layer_path.exists() or not info_path.exists():
        info = prepare_layer(spec, layer_path, threads=1)
        atomic_json(info_path, info)
    info = json.loads(info_path.read_text())
    step = plan.checkpoint_step_deg
    angles = np.arange(math.ceil(plan.tilt_start_deg / step) * step + step, plan.max_deg, step)
    meta = tilt_test(spec, layer_path, d / "tilt.npz", plan.tilt_rate_deg_per_s,
                     plan.tilt_start_deg, plan.max_deg, tuple(angles), d, threads=1)
    meta.update(layer=info, W=W, seed=seed, wall_s=time.perf_counter() - t0)
    atomic_json(d / "tilt.json", meta)
    return meta


def rate_task(plan_d: dict, W: float, seed: int, layer_dir: str, rate: float) -> dict:
    """The same layer tilted again at another rate (no checkpoints)."""
    import numba

    numba.set_num_threads(1)
    plan = CampaignPlan.from_dict(plan_d)
    spec = plan.spec(W, seed)
    d = Path(layer_dir)
    t0 = time.perf_counter()
    meta = tilt_test(spec, d / "layer.npz", d / f"tilt_rate{rate:g}.npz", rate,
                     plan.tilt_start_deg, plan.max_deg, threads=1)
    meta.update(W=W, seed=seed, rate_deg_per_s=rate, wall_s=time.perf_counter() - t0)
    atomic_json(d / f"tilt_rate{rate:g}.json", meta)
    return meta


def shot_task(plan_d: dict, shot: dict) -> dict:
    """One impact (or control) from a tilt checkpoint; writes ``dem/shots/RUN.npz`` and the
    labkit waveform (impacts only)."""
    import numba

    numba.set_num_threads(1)
    plan = CampaignPlan.from_dict(plan_d)
    spec = plan.spec(shot["W"], shot["seed"])
    t0 = time.perf_counter()
    sensor = plan.sensor_model()
    meta = impact_shot(spec, shot["checkpoint"], shot["dem_path"], shot["theta_deg"],
                       shot["speed_mps"], after_s=plan.after_s, projectile_d=plan.projectile_d,
                       projectile_mass_kg=plan.projectile_mass_kg, threads=1,
                       rate_hz=sensor.rate_hz if sensor else LAB_RATE_HZ, sensor=sensor,
                       sensor_key=(plan.seed, shot["run_id"]))
    if shot.get("waveform_path"):
        with np.load(shot["dem_path"]) as z:  # the record as the lab's recorder writes it
            t, a = z["t_lab_s"], z["accel_lab_mps2"]
        buf = io.StringIO()
        buf.write("time_s,accel_mps2\n")
        np.savetxt(buf, np.column_stack([t, a]), fmt="%.9g", delimiter=",")
        atomic_write_text(shot["waveform_path"], buf.getvalue())
    meta.update(shot)
    meta["wall_s"] = time.perf_counter() - t0
    atomic_json(Path(shot["dem_path"]).with_suffix(".json"), meta)
    return meta


def _safe(fn, *args):
    try:
        return {"ok": True, **fn(*args)}
    except Exception as exc:  # noqa: BLE001 - reported; the campaign goes on
        return {"ok": False, "task": f"{fn.__name__}{args[1:]!r}"[:300],
                "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}


def _largest_overlap(impacts: list[dict]) -> dict | None:
    """The impact with the largest grain overlap: its run, overlap and the shots' limit [d]
    (None without impacts, or from shots written before they recorded it)."""
    rec = [s for s in impacts if s.get("max_overlap_d") is not None]
    if not rec:
        return None
    s = max(rec, key=lambda s: s["max_overlap_d"])
    return {"run_id": s["run_id"], "overlap_d": s["max_overlap_d"],
            "limit_d": s["max_overlap_limit_d"], "speed_mps": s["speed_mps"],
            "recorded": len(rec), "impacts": len(impacts)}


def _holds(impacts: list[dict]) -> dict | None:
    """How long the impacts held their layer for a quiet baseline: the shots held beyond their
    first window, the longest hold, and the shots still not quiet (None without impacts, or
    from shots written before they recorded it)."""
    rec = [s for s in impacts if s.get("hold_s") is not None]
    if not rec:
        return None
    # ties (holds are whole windows) go to the first run_id, not to whichever task ended first
    longest = min(rec, key=lambda s: (-s["hold_s"], s["run_id"]))
    return {"recorded": len(rec), "impacts": len(impacts),
            "creep_s": min(s["creep_s"] for s in rec), "quiet_sigma": rec[0]["quiet_sigma"],
            "held_longer": sorted(s["run_id"] for s in rec if s["hold_s"] > s["creep_s"]),
            "longest_hold_s": longest["hold_s"], "longest_run_id": longest["run_id"],
            "not_quiet": sorted(s["run_id"] for s in rec if not s["baseline_quiet"]),
            "max_departure_sigma": max(s["baseline_departure_sigma"] for s in rec)}


# ---------------------------------------------------------------------------- planning

def _speeds(rng, n, plan: CampaignPlan, strata=None):
    """n impact speeds [m/s] from the plan's law; ``strata`` (a permutation of range(n)):
    the k-th speed drawn within the strata[k]-th of n equal slices of the log-uniform law's
    range (stratified sampling; the gamma law ignores it)."""
    if plan.speed_law == "loguniform":
        lo, hi = math.log(plan.speed_min_mps), math.log(plan.speed_max_mps)
        u = rng.uniform(0, 1, n)
        if strata is not None:
            u = (np.asarray(strata) + u) / n
        return [float(math.exp(lo + (hi - lo) * x)) for x in u]
    shape = 1.0 / plan.speed_cv**2
    out = []
    while len(out) < n:  # redraw above the cap (not clipped: no pile-up at the cap)
        v = rng.gamma(shape, plan.speed_mean_mps / shape)
        if 0 < v <= plan.speed_max_mps:
            out.append(float(v))
    return out


def plan_shots(plan: CampaignPlan, tilt: dict, iw: int, out: Path) -> list[dict]:
    """The impacts and controls on one tilted layer: angles among its checkpoints within
    [slip - span, slip - gap] (of ``max_deg`` if it never slipped), speeds from the plan's
    law (or the plan's grid); each control at the angle (from the same checkpoint) of
    impacts, the first ``controls_per_layer`` distinct angles of them, so that a control
    differs from those impacts in the projectile's speed alone; one seeded stream per layer,
    so a rerun plans the same shots."""
    W, seed = tilt["W"], tilt["seed"]
    top = tilt["theta_slip_deg"] if tilt["slipped"] else plan.max_deg
    cps = {float(k): v for k, v in tilt["checkpoints"].items()}
    ok = sorted(a for a in cps if top - plan.shot_span_deg <= a <= top - plan.shot_gap_deg)
    if not ok:
        return []
    rng = np.random.default_rng([plan.seed, iw, seed])
    n = plan.shots_per_layer
    arr = np.array(ok)

    def nearest(a):  # the checkpoint angle nearest a [deg]
        return float(arr[np.argmin(np.abs(arr - a))])

    if plan.grid_gap_deg:
        angles = [nearest(top - g) for g in plan.grid_gap_deg for _ in plan.grid_speed_mps]
        speeds = [float(v) for _ in plan.grid_gap_deg for v in plan.grid_speed_mps]
    elif plan.stratified:
        # one shot in each of n equal slices of the angle window and of the speed law's
        # range (log speed for the log-uniform law), the two paired at random: the shots
        # cover the plane of (distance to the slip, strength) evenly (Latin hypercube)
        lo, hi = top - plan.shot_span_deg, top - plan.shot_gap_deg
        want = lo + (hi - lo) * (rng.permutation(n) + rng.uniform(0, 1, n)) / n
        angles = [nearest(a) for a in want]
        speeds = _speeds(rng, n, plan, strata=rng.permutation(n))
    else:
        angles = [float(a) for a in rng.choice(ok, n + plan.controls_per_layer)][:n]
        speeds = _speeds(rng, n, plan)
    distinct = list(dict.fromkeys(angles)) or [float(ok[0])]
    angles += [distinct[k % len(distinct)] for k in range(plan.controls_per_layer)]
    speeds += [0.0] * plan.controls_per_layer
    shots = []
    for k, (th, v) in enumerate(zip(angles, speeds, strict=True)):
        control = v == 0.0
        run_id = f"DEM-W{round(W * 1e4):04d}-s{seed}-{'c' if control else ''}{k:02d}"
        shots.append({"run_id": run_id, "W": W, "seed": seed, "theta_deg": float(th),
                      "speed_mps": v, "checkpoint": cps[float(th)],
                      "dem_path": str(out / "dem" / "shots" / f"{run_id}.npz"),
                      "waveform_path": None if control else
                      str(out / "waveforms" / f"{run_id}.csv"),
                      "layer_theta_slip_deg": tilt["theta_slip_deg"] if tilt["slipped"] else None})
    return shots


# ---------------------------------------------------------------------------- the folder

def _campaign_toml(plan: CampaignPlan, preset_name: str, shots: list[dict],
                   thickness_mm: float) -> str:
    spec = plan.spec(0.0, 0)
    sensor = plan.sensor_model()
    d_mm = spec.grain_d_m * 1e3
    v = np.array([s["speed_mps"] for s in shots]) if shots else np.array([plan.speed_mean_mps])
    lines = [
        f"# Simulated campaign written by dem (dem campaign --preset {preset_name}); the DEM's",
        "# own records (layers, tilt traces, every shot's grains) are in dem/.",
        "[campaign]",
        f'name = "{plan.name}"',
        f'description = "DEM: {len(plan.W)} water contents x {len(plan.seeds)} layers, tilt '
        f'tests at {plan.tilt_rate_deg_per_s:g} deg/s and impacts; time on the lab clock '
        f'(t_dem x sqrt(6 mm / D)); Bond number {spec.bond_number:.3g}; bridges form '
        f'{"on contact" if spec.bridge_formation == "contact" else "within reach"}"',
        "",
        "[setup]",
        f"grain_diameter_mm = {d_mm:g}",
        f"grain_dispersion = {spec.dispersion:g}",
        f"grain_density_kgpm3 = {spec.density_kgpm3:.6g}",
        f"container_width_mm = {spec.width_d * d_mm:g}",
        f"container_length_mm = {spec.length_d * d_mm:g}",
        f"layer_thickness_mm = {thickness_mm:.6g}",
        f"projectile_diameter_mm = {plan.projectile_d * d_mm:g}",
        f"projectile_mass_g = {plan.projectile_mass_kg * 1e3:g}",
        f"impact_speed_mps = {float(v.mean()):.4g}   # mean; runs.csv speed_mps per shot",
        f"impact_speed_err_mps = {float(v.std()):.4g}   # their sd",
        f"gravity_mps2 = {wet.STANDARD_GRAVITY_MPS2:g}",
        "",
        "[accelerometer]",
        f"sampling_rate_hz = {sensor.rate_hz if sensor else LAB_RATE_HZ:g}",
        'unit = "m/s^2"',
        'time_unit = "s"',
        "# the base grains' net vertical contact acceleration: the pulse from above presses",
        "# them down (a negative lobe), then the beads push them back up (positive). Both lobes",
        "# carry the same impulse (the grains start and end at rest), so either may be the",
        "# larger: read on one side, the downward one, the observable of the attenuation law",
        "# and so of k from the law (dem.bed.fit: the downward peak, as the paper's DEM) and the",
        "# sign of the lab's spike; [reduction] peak_sign = 'declared'",
        'polarity = "negative"',
        f"# the sensor (dem.wetlayer.sensor): {sensor.describe()}" if sensor else
        "# no sensor model: the DEM's record, noise-free, sampled on the lab's clock",
        "",
    ]
    lines += ["[reduction]",
              "# alpha_peak is the largest downward excursion (the declared polarity's side),",
              "# not the largest of either sign",
              'peak_sign = "declared"',
              "# the record's time 0 is the projectile's release 1e-4 d above the grain it",
              "# touches: the impact is there, as a triggered lab record has it, and is not",
              "# searched for (a slow shot's pulse may not stand above the noise, and the",
              "# first larger excursion is then the layer's own later motion, not the impact)",
              'onset_method = "origin"']
    if plan.pulse_window_tc > 0:
        tc = plan.contact_time_lab_s()
        win = plan.pulse_window_tc * tc
        lines += [
            f"# the impact's pulse at the base lasts a few of the projectile's contact times "
            f"(t_c = {tc * 1e3:.4g} ms on the lab clock);",
            f"# alpha_peak is read within {plan.pulse_window_tc:g} t_c of the onset, so a "
            "layer sliding over the sensor later is not taken for the impact",
            f"pulse_window_s = {win:.6g}",
            f"search_window_s = {win:.6g}",
            "",
        ]
    return "\n".join(lines)


def _csv(rows: list[dict], cols: list[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def write_campaign_files(out: Path, plan: CampaignPlan, preset_name: str, tilts: list[dict],
                         shots: list[dict]) -> dict:
    """campaign.toml, runs.csv and theta_m.csv from the finished tasks (atomic writes)."""
    impacts = [s for s in shots if s["speed_mps"] > 0]
    thick = {(t["W"], t["seed"]): t["layer"]["thickness_d"] * t["layer"]["spec"]["grain_d_m"]
             * 1e3 for t in tilts}
    mean_thick = float(np.mean(list(thick.values())))
    rows = []
    for s in sorted(impacts, key=lambda s: s["run_id"]):
        slip = s.get("layer_theta_slip_deg")
        rows.append({"run_id": s["run_id"], "W": f"{s['W']:g}", "theta_deg": f"{s['theta_deg']:g}",
                     "outcome": s["outcome"],
                     "waveform": Path(s["waveform_path"]).relative_to(out).as_posix(),
                     "thickness_mm": f"{thick[(s['W'], s['seed'])]:.4g}",
                     # the speed at impact, as a lab measures it (a slow projectile that
                     # falls into a pocket before it touches hits faster than it started)
                     "speed_mps": f"{s.get('impact_speed_mps') or s['speed_mps']:.4g}",
                     # the layer's own slip angle: its theta_m (labkit --theta-m shot reads
                     # each shot against it; empty where the layer never slipped)
                     "theta_m_deg": f"{slip:.3f}" if slip is not None else "",
                     "notes": f"DEM layer seed {s['seed']}; its slip angle "
                              + (f"{slip:.2f} deg" if slip is not None else "above max")
                              + f"; mean downslope motion {s['mean_downslope_d']:.3f} d"})
    atomic_write_text(out / "runs.csv", _csv(rows, ["run_id", "W", "theta_deg", "outcome",
                                                    "waveform", "thickness_mm", "speed_mps",
                                                    "theta_m_deg", "notes"]))
    tm = [{"W": f"{t['W']:g}", "theta_m_deg": f"{t['theta_slip_deg']:.3f}"}
          for t in sorted(tilts, key=lambda t: (t["W"], t["seed"])) if t["slipped"]]
    atomic_write_text(out / "theta_m.csv", _csv(tm, ["W", "theta_m_deg"]))
    atomic_write_text(out / "campaign.toml", _campaign_toml(plan, preset_name, impacts,
                                                            mean_thick))
    return {"runs": len(rows), "theta_m_rows": len(tm), "layer_thickness_mm": mean_thick}


def _theta_table(tilts: list[dict]) -> list[dict]:
    out = []
    for W in sorted({t["W"] for t in tilts}):
        th = [t["theta_slip_deg"] for t in tilts if t["W"] == W and t["slipped"]]
        never = [t["seed"] for t in tilts if t["W"] == W and not t["slipped"]]
        out.append({"W": W, "n": len(th), "theta_m_mean_deg": float(np.mean(th)) if th else None,
                    "theta_m_sd_deg": float(np.std(th, ddof=1)) if len(th) > 1 else None,
                    "modes": sorted({t["mode"] for t in tilts if t["W"] == W and t["slipped"]}),
                    "never_slipped_seeds": never})
    return out


def run_campaign(preset, out_dir, scheduler: str | None = None, n_workers: int | None = None,
                 progress: bool = True, client=None) -> dict:
    """Run (or resume) a simulated campaign into ``out_dir``; returns its summary (also written
    to ``out_dir/dem/summary.json``). Failed tasks are listed there and left out of the
    campaign files, which say how many shots they hold."""
    import contextlib

    from ..cluster import dask_client

    plan = load_campaign_preset(preset)
    preset_name = str(preset) if str(preset) in CAMPAIGN_PRESETS else Path(preset).stem
    out = Path(out_dir)
    ctx = contextlib.nullcontext(client) if client is not None else dask_client(scheduler,
                                                                                n_workers)
    with ctx as cl:
        if not plan.depths:
            return _run_plan(plan, preset_name, out, cl, progress)
        return _run_depths(plan, preset_name, out, cl, progress)


def _earlier_wall(summary_path: Path) -> float:
    """The wall time [s] an earlier run of a campaign folder recorded in its summary (0 for a
    first run): a resume adds its own to it."""
    if not summary_path.exists():
        return 0.0
    try:
        return float(json.loads(summary_path.read_text()).get("wall_s", 0.0))
    except (ValueError, TypeError):
        return 0.0


def _run_depths(plan: CampaignPlan, preset_name: str, out: Path, cl, progress: bool) -> dict:
    """A depth study: each [[depth]] a campaign in ``out/depth_<Z>d``, one after the other on
    the same cluster; ``out/depth_study.json`` lists them with their wall times."""
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    rows, failed = [], []
    for name, sub in plan.depth_plans():
        if progress:
            print(f"depth study: {name} ({sub.spec(0.0, 0).thickness_d:g} grains deep, "
                  f"{len(sub.W)} W x {len(sub.seeds)} layers)", flush=True)
        s = _run_plan(sub, f"{preset_name} ({name})", out / name, cl, progress)
        failed += [{**f, "task": f"{name}: {f['task']}"} for f in s["failed"]]
        rows.append({"folder": name, "thickness_nominal_d": sub.spec(0.0, 0).thickness_d,
                     "layer": dict(sub.layer), "seeds": list(sub.seeds), "wall_s": s["wall_s"],
                     "task_wall_s": s["task_wall_s"], "theta_m": s["theta_m"],
                     "layers": s["layers"], "shots": {k: s["shots"][k] for k in
                                                      ("impacts", "collapse", "crater")},
                     "files": s["files"], "failed": len(s["failed"])})
    this_run = time.perf_counter() - t0
    summary = {"preset": preset_name, "out": str(out), "depth_study": True,
               "smoke_test": plan.smoke_test,
               "wall_s": _earlier_wall(out / "depth_study.json") + this_run,
               "wall_s_this_run": this_run,
               "depths": rows, "failed": failed}
    atomic_json(out / "depth_study.json", summary)
    return summary


def _run_plan(plan: CampaignPlan, preset_name: str, out: Path, cl, progress: bool) -> dict:
    """One campaign (one layer geometry) into ``out`` on the client ``cl``."""
    from ..cluster import collect

    (out / "dem" / "shots").mkdir(parents=True, exist_ok=True)
    (out / "waveforms").mkdir(parents=True, exist_ok=True)
    plan_d = plan.to_dict()
    old_plan = out / "dem" / "plan.json"
    if old_plan.exists():  # a resume: only of the same plan (its layers and shots are reused)
        keys = plan_differences(json.loads(old_plan.read_text()), plan_d)
        if keys:
            raise ValueError(f"{old_plan}: {out} holds a campaign of another plan (differs in "
                             f"{', '.join(keys)}); a rerun only resumes the same plan: give "
                             "another --out")
    atomic_json(out / "dem" / "plan.json", {"preset": preset_name, **plan_d})
    t0 = time.perf_counter()
    failed = []
    # 1. layers and their tilt tests
    tilts, todo = [], []
    for W in plan.W:
        for seed in plan.seeds:
            ld = _layer_dir(out, W, seed)
            if (ld / "tilt.json").exists():
                tilts.append(json.loads((ld / "tilt.json").read_text()))
            else:
                todo.append(cl.submit(_safe, layer_task, plan_d, W, seed, str(ld),
                                      pure=False, key=f"layer-{out.name}-W{W:g}-s{seed}"))
    for r in collect(cl, todo, "layers", progress):
        (tilts if r.pop("ok") else failed).append(r)
    # 2. shots, controls and the rate checks
    shots, todo = [], []
    for t in tilts:
        for s in plan_shots(plan, t, plan.W.index(t["W"]), out):
            p = Path(s["dem_path"]).with_suffix(".json")
            if p.exists():
                shots.append(json.loads(p.read_text()))
            else:
                todo.append(cl.submit(_safe, shot_task, plan_d, s, pure=False,
                                      key=f"shot-{out.name}-{s['run_id']}"))
    rates = []
    if plan.rate_check_deg_per_s > 0:
        for t in tilts:
            if t["seed"] != plan.seeds[0]:
                continue
            ld = _layer_dir(out, t["W"], t["seed"])
            p = ld / f"tilt_rate{plan.rate_check_deg_per_s:g}.json"
            if p.exists():
                rates.append(json.loads(p.read_text()))
            else:
                todo.append(cl.submit(_safe, rate_task, plan_d, t["W"], t["seed"], str(ld),
                                      plan.rate_check_deg_per_s, pure=False,
                                      key=f"rate-{out.name}-W{t['W']:g}"))
    for r in collect(cl, todo, "tasks", progress):
        if not r.pop("ok"):
            failed.append(r)
        elif "run_id" in r:
            shots.append(r)
        else:
            rates.append(r)
    if not tilts:
        raise RuntimeError(f"{out}: no layer could be prepared and tilted: "
                           + "; ".join(f["error"] for f in failed))
    files = write_campaign_files(out, plan, preset_name, tilts, shots)
    impacts = [s for s in shots if s["speed_mps"] > 0]
    controls = [s for s in shots if s["speed_mps"] == 0]
    by_layer = {(t["W"], t["seed"]): t for t in tilts}
    rate_rows = [{"W": r["W"], "seed": r["seed"], "rate_deg_per_s": r["rate_deg_per_s"],
                  "theta_slip_deg": r["theta_slip_deg"] if r["slipped"] else None,
                  "at_plan_rate_deg": by_layer[(r["W"], r["seed"])]["theta_slip_deg"]
                  if by_layer[(r["W"], r["seed"])]["slipped"] else None} for r in rates]
    this_run = time.perf_counter() - t0
    summary = {
        "preset": preset_name, "out": str(out), "smoke_test": plan.smoke_test,
        # the wall time of every run of this folder that finished, summed (a resume adds its
        # own to the earlier runs'; a run killed before its end is not counted), and this run's
        "wall_s": _earlier_wall(out / "dem" / "summary.json") + this_run,
        "wall_s_this_run": this_run,
        # the tasks' own wall times summed (layers, tilts, shots, rate checks; those done in
        # an earlier run of a resumed campaign included): the campaign's cost in core-seconds
        "task_wall_s": float(sum(t.get("wall_s", 0.0) for t in tilts)
                             + sum(s.get("wall_s", 0.0) for s in shots)
                             + sum(r.get("wall_s", 0.0) for r in rates)),
        "theta_m": _theta_table(tilts),
        "layers": [{k: t[k] for k in ("W", "seed", "slipped", "theta_slip_deg", "mode",
                                      "bottom_over_top", "wall_s") if k in t}
                   | {"packing_fraction": t["layer"]["packing_fraction"],
                      "thickness_d": t["layer"]["thickness_d"],
                      "grains": t["layer"]["grains"]} for t in tilts],
        "shots": {"impacts": len(impacts),
                  "collapse": sum(s["outcome"] == "collapse" for s in impacts),
                  "crater": sum(s["outcome"] == "crater" for s in impacts),
                  "max_overlap": _largest_overlap(impacts), "holds": _holds(impacts)},
        "controls": [{"run_id": s["run_id"], "W": s["W"], "theta_deg": s["theta_deg"],
                      "outcome": s["outcome"], "mean_downslope_d": s["mean_downslope_d"],
                      "collapse_d": s.get("collapse_d"),
                      "noise_peak_mps2": s["alpha_peak_dem_mps2"]} for s in controls],
        "rate_check": rate_rows,
        "failed": [{k: f[k] for k in ("task", "error")} for f in failed],
        "files": files,
    }
    atomic_json(out / "dem" / "summary.json", summary)
    return summary
