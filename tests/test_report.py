"""The report as a reader sees it: produced, self-contained, rendered by a browser."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from labkit.analysis import analyse_campaign
from labkit.report import write_report

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def report(synth_campaign, tmp_path_factory):
    root, truth = synth_campaign
    out = tmp_path_factory.mktemp("report")
    an = analyse_campaign(root, progress=False, n_draws=5000)
    return an, write_report(an, out, command="test"), truth


def test_report_files_and_content(report):
    an, paths, truth = report
    html = paths["index.html"].read_text()
    for text in ("Phase diagrams", "Error budget", "&theta;<sub>m</sub>(W)", "Rejected inputs", "Provenance",
                 "a dry pile flows at its surface"):
        assert text.lower() in html.lower()
    # provenance: every input's SHA-256, as ingest hashed it, on the page
    hashes = an.ingest.campaign.hashes
    assert hashes and all(len(h) == 64 and h in html for h in hashes.values())
    assert "src=\"http" not in html and "src='http" not in html  # self-contained
    k = json.loads(paths["k.json"].read_text())
    assert set(k) >= {"k_attenuation", "k_shots", "theta_m_plateau", "attenuation", "versions"}
    assert k["k_attenuation"]["montecarlo"]["k_low"] < k["k_attenuation"]["montecarlo"]["k_high"]
    # the plateau estimate is consistent with the synthetic truth
    p = k["theta_m_plateau"]
    assert abs(p["mean_deg"] - truth["theta_m_plateau_deg"]) < 4 * p["sem_deg"]
    # the criteria (issue 24): the section, criteria.json as the CLI gives it, and each
    # fitted shot's slide over the k grid, the same shots as the k fit
    assert "Which part of the pulse collapses the layer" in html
    cj = json.loads(paths["criteria.json"].read_text())
    assert set(cj["criteria"]) == {"angle", "peak", "newmark", "impulse", "arias"}
    assert cj["criteria"]["peak"]["n"] == cj["criteria"]["angle"]["n"] == an.shot_fit.n
    # the selection rule and its tests, on the page and in the file (issue 35)
    assert cj["selection"]["preferred"] == cj["preferred"]
    assert "simplest one that no richer one rejects" in html
    assert any(t["test"] == "boundary LR" for t in cj["selection"]["tests"])
    # k from the shots: the prior and how far other priors move the interval
    ks = k["k_shots"]
    assert ks["prior"] == "k uniform on (0, 1]" and len(ks["prior_sensitivity"]["alternatives"]) == 5
    assert "The interval under other priors" in html
    import pandas as pd

    per = pd.read_csv(paths["criteria_shots.csv"])
    assert list(per["run_id"]) == list(an.fit_shots["run_id"])
    cols = [c for c in per.columns if c.startswith("slide_m_k")]
    # 7 per decade from k = 0.001 to K_MAX = 1, the largest k the criteria assume
    assert len(cols) == 22 and cols[-1] == "slide_m_k1" and (per[cols].to_numpy() >= 0).all()
    v = per[cols].to_numpy()
    v = np.where(np.isinf(v), 1e300, v)  # (inf: a_c <= 0, the layer slides with no impact)
    assert (np.diff(v, axis=1) >= 0).all()  # D grows with k


def test_report_renders_in_headless_chromium(report, tmp_path):
    if shutil.which("chromium") is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    _, paths, _ = report
    png = tmp_path / "shot.png"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "render_report.py"),
                        str(paths["index.html"]), "--out", str(png), "--height", "3000"],
                       capture_output=True, text=True, timeout=180, check=False)
    assert r.returncode == 0, r.stderr
    from PIL import Image

    im = Image.open(png)
    assert im.size == (1200, 3000)
    # the page is not blank: the figures put many distinct colours on it
    assert len(im.convert("RGB").getcolors(maxcolors=1 << 20) or []) > 100


#: The committed pages a reader opens first (issue 25, item 4): the example, the simulated
#: campaign's two pages and the depth study's.
COMMITTED_PAGES = ["reports/example/index.html", "reports/dem_wet/index.html",
                   "reports/dem_wet/labkit/index.html", "reports/dem_depth/index.html",
                   "reports/dem_depth/depth_6d/index.html"]


@pytest.mark.parametrize("page", ["the test report"] + COMMITTED_PAGES)
def test_pages_load_every_image_and_fit_a_laptop_window(page, report):
    """In headless Chromium at 1024 px: every image loads and nothing is wider than the
    window (a table or figure that makes the reader scroll sideways). Without Chromium this
    is a skip with the reason, never a pass."""
    if shutil.which("chromium") is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    sys.path.insert(0, str(ROOT / "scripts"))
    from render_report import probe

    path = report[1]["index.html"] if page == "the test report" else ROOT / page
    got = probe(Path(path), width=1024)
    assert got["broken_images"] == [], got
    assert got["images"] >= 2
    assert got["scroll_width"] <= got["window_width"], got


def _page_text(html: str) -> str:
    """What a reader reads of a page: no tags, no embedded images, entities decoded."""
    import html as html_mod
    import re

    text = re.sub(r"data:image/[a-z]+;base64,[A-Za-z0-9+/=]+", "", html)
    text = re.sub(r"<(script|style)[^>]*>.*?</\1>", " ", text, flags=re.S)
    return html_mod.unescape(re.sub(r"<[^>]+>", " ", text))


@pytest.mark.parametrize("page", ["the test report"] + COMMITTED_PAGES)
def test_no_nan_on_a_page(page, report):
    """Issue 25, item 4: a value that is not a number is said in words ("one layer, no
    spread", "-", a bound), never printed as nan on a page."""
    import re

    path = report[1]["index.html"] if page == "the test report" else ROOT / page
    text = _page_text(Path(path).read_text())
    # (lower case: how Python and pandas print a NaN; the flags' descriptions name "NaN")
    hits = [m.group(0) for m in re.finditer(r".{0,30}\bnan\b.{0,30}", text)]
    assert hits == []
    # the check itself finds one
    assert re.search(r"\bnan\b", _page_text("<td>61.84 +/- nan deg</td>"))


def test_the_probe_sees_a_broken_image_and_a_wide_page(tmp_path):
    """The check above can fail: a page with a missing image and a 3000 px block."""
    if shutil.which("chromium") is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    sys.path.insert(0, str(ROOT / "scripts"))
    from render_report import probe

    bad = tmp_path / "bad.html"
    bad.write_text("<html><head></head><body><img src='missing.png' alt='gone'>"
                   "<div style='width:3000px'>wide</div></body></html>")
    got = probe(bad, width=1024)
    assert got["broken_images"] == ["gone"] and got["scroll_width"] > 1024


def test_lint_is_clean():
    ruff = shutil.which("ruff") or str(Path(sys.executable).parent / "ruff")
    if not Path(ruff).exists():
        pytest.skip("ruff is not installed")
    r = subprocess.run([ruff, "check", str(ROOT)], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout


def test_per_shot_thickness_is_said_with_the_k_it_would_give(synth_campaign, tmp_path):
    """runs.csv thickness_mm (issue 22: the README had said it overrides the campaign's per
    shot; k always used campaign.toml's): kept per shot, and where the fitted shots' own
    thicknesses differ from layer_thickness_mm the analysis says so, with k from the law at
    the two ends of their range (labkit.model.k_from_attenuation at those Z)."""
    import shutil

    import pandas as pd

    from labkit.analysis import analyse_campaign
    from labkit.attenuation import PAPER_ATTENUATION
    from labkit.model import Base, k_from_attenuation

    src, _ = synth_campaign
    root = tmp_path / "camp"
    shutil.copytree(src, root)
    an = analyse_campaign(root, progress=False, n_draws=2000)
    assert not [n for n in an.notes if "own thickness_mm" in n]  # none given: nothing said
    runs = pd.read_csv(root / "runs.csv", dtype=str, keep_default_na=False)
    runs["thickness_mm"] = ["25" if i % 2 else "31" for i in range(len(runs))]
    runs.to_csv(root / "runs.csv", index=False)
    an = analyse_campaign(root, progress=False, n_draws=2000)
    note = next(n for n in an.notes if "own thickness_mm" in n)
    s = an.ingest.campaign.setup
    kw = dict(grain_m=s.grain_diameter_m, base=Base.rectangle(s.container_width_m,
                                                              s.container_length_m))
    for z in (25e-3, 31e-3):
        want = k_from_attenuation(PAPER_ATTENUATION, thickness_m=z, **kw).k
        assert f"{want:.4g}" in note
    assert "from 25 to 31 mm" in note and "layer_thickness_mm = 28 mm" in note
    assert set(an.ingest.shots["thickness_mm"].astype(float)) == {25.0, 31.0}


@pytest.mark.slow
def test_per_shot_figures_in_parallel_are_the_serial_ones(synth_campaign, tmp_path):
    """Issue 23, item 7: the report draws its per-shot figures in worker processes for large
    campaigns; the files are the same, byte for byte, as one process draws them."""
    from labkit.campaign import PARALLEL_MIN_SHOTS, ingest_campaign
    from labkit.report import write_shot_figures

    src, _ = synth_campaign
    ing = ingest_campaign(src, progress=False)
    assert len(ing.shots) >= PARALLEL_MIN_SHOTS  # (so that two workers are used)
    n1 = write_shot_figures(ing, tmp_path / "one", workers=1)
    n2 = write_shot_figures(ing, tmp_path / "two", workers=2)
    assert n1 == n2 == len(ing.shots)
    one = sorted(p.name for p in (tmp_path / "one").iterdir())
    assert one == sorted(p.name for p in (tmp_path / "two").iterdir())
    for name in one:
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()


@pytest.mark.slow
def test_a_plateau_without_spread_is_said_so(synth_campaign, tmp_path):
    """Issue 23, item 8: theta_m repeated five times at each W but all equal: the page says
    the repeats have no spread (it said "fewer than two water contents with repeated
    measurements")."""
    import shutil

    import pandas as pd

    src, _ = synth_campaign
    root = tmp_path / "camp"
    shutil.copytree(src, root)
    tm = pd.read_csv(root / "theta_m.csv")
    tm["theta_m_deg"] = tm.groupby("W")["theta_m_deg"].transform("first")
    tm.to_csv(root / "theta_m.csv", index=False)
    an = analyse_campaign(root, progress=False, n_draws=2000)
    paths = write_report(an, tmp_path / "rep")
    html = paths["index.html"].read_text()
    assert "repeated measurements that are all equal" in html
    assert "fewer than two water contents" not in html


def _markers_under_legends(fig):
    """Markers (scatter points, marked lines) whose centre lies inside their axes' legend."""
    from matplotlib.collections import PathCollection

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    hits = []
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None:
            continue
        box = leg.get_window_extent(renderer)
        pts = [c.get_offset_transform().transform(c.get_offsets()) for c in ax.collections
               if isinstance(c, PathCollection) and len(c.get_offsets())]
        pts += [ln.get_transform().transform(np.column_stack([ln.get_xdata(),
                                                              ln.get_ydata()]).astype(float))
                for ln in ax.lines
                if ln.get_marker() not in (None, "None", "", " ") and len(ln.get_xdata())]
        for p in pts:
            n = int(((p[:, 0] >= box.x0) & (p[:, 0] <= box.x1) & (p[:, 1] >= box.y0)
                     & (p[:, 1] <= box.y1)).sum())
            if n:
                hits.append((ax.get_title(), n))
    return hits


def test_no_legend_over_a_marker(report):
    """Issue 25, item 4: the phase diagrams' and the criteria figure's legends lie where no
    marker is (outside the axes). The check fails on a legend placed over the points."""
    import matplotlib.pyplot as plt

    from labkit.figures import alpha_theta_diagram, theta_w_diagram

    an = report[0]
    sh = an.shots[(an.shots["W"] >= an.w_range[0]) & (an.shots["W"] <= an.w_range[1])]
    figs = [theta_w_diagram(an.conditions, an.theta_m_tbl),
            alpha_theta_diagram(sh, an.plateau["mean_deg"], k_att=an.k_linear,
                                k_shots=an.shot_fit, g=9.80665, w_range=an.w_range)]
    for fig in figs:
        assert _markers_under_legends(fig) == []
    # the check itself: a legend put in the middle of a cloud of points is found
    fig, ax = plt.subplots()
    ax.scatter(np.random.default_rng(0).uniform(0, 1, 500), np.random.default_rng(1)
               .uniform(0, 1, 500), label="points")
    ax.legend(loc="center")
    assert _markers_under_legends(fig)
    plt.close("all")


def test_a_bound_says_what_its_band_is(tmp_path):
    """Issue 25, item 4: where the shots only bound k (separated outcomes), the alpha-theta
    caption says what the hatched band is and why the separating range in the text differs."""
    from labkit.model import ShotFit
    from labkit.report import _bound_caption

    fit = ShotFit("separated", "", 15, 4, k_low=0.2559, k_high=0.5702,
                  k_separating=(0.2059, 0.6235), theta_m_deg=63.94)
    text = _bound_caption(fit)
    assert "0.2559 - 0.5702" in text and "0.2059 - 0.6235" in text
    assert "need not coincide" in text
    assert "one side only" in _bound_caption(ShotFit("one_class", "", 5, 0))
    assert _bound_caption(ShotFit("fit", "", 50, 20)) == ""


def test_waveform_figure_refuses_nothing_to_draw_and_draws_each_example():
    """An ingest without kept examples (keep_examples = 0, the default) gave an empty frame with
    axes 0-1 that looked like a figure; now a message says why. Two examples: two panels, each
    with both axis labels and the record drawn."""
    import matplotlib.pyplot as plt
    from obspy import Trace

    from labkit.figures import waveform_figure
    from labkit.reduce import reduce_trace
    from labkit.synth import SynthConfig, synth_waveform

    with pytest.raises(ValueError, match="keep_examples"):
        waveform_figure([])
    cfg = SynthConfig()
    rng = np.random.default_rng(0)
    ex = []
    for rid, a in (("A", 5.0), ("B", 9.0)):
        t, x = synth_waveform(a, 0.02, cfg, rng)
        tr = Trace(x, header={"sampling_rate": cfg.sampling_rate_hz})
        ex.append((rid, tr, reduce_trace(tr), "crater"))
    fig = waveform_figure(ex)
    drawn = [ax for ax in fig.axes if ax.lines]
    assert len(drawn) == 2
    assert all(ax.get_xlabel() and ax.get_ylabel() for ax in drawn)
    plt.close(fig)
