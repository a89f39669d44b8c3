"""The house's layout (DESIGN.md's rooms), checked on the source as it is: dem is an engine with
two experiments built on it, ``dem.bed`` (the paper's dry bed) and ``dem.wetlayer`` (the wet,
inclined layer); each imports the engine and never the other, the engine imports neither, the
kernels import nothing of the package, labkit never imports dem, and dem's modules import one
another without a circle (lazy imports inside functions included: a circle hidden in a function
is still a circle)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every module a file imports (top level and inside functions), as absolute names."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text("utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            # `from . import wet` imports the module dem.wetlayer.wet
            out.update(f"{mod}.{a.name}" for a in node.names)
    return out


def _sources(top: str) -> dict[str, set[str]]:
    return {_module_name(p): _imports(p) for p in sorted((ROOT / top).rglob("*.py"))}


DEM = _sources("dem")


def _within(mods: set[str], known) -> set[str]:
    """The names in ``mods`` that are modules of ``known`` (a name `pkg.mod.func` counts as pkg.mod)."""
    out = set()
    for m in mods:
        parts = m.split(".")
        for i in range(len(parts), 0, -1):
            cand = ".".join(parts[:i])
            if cand in known:
                out.add(cand)
                break
    return out


def test_layout_is_what_the_docs_say():
    assert {"dem.bed", "dem.wetlayer", "dem.kernels"} <= set(DEM)
    for exp, mods in (("dem.bed", {"prepare", "ensemble", "fit", "report", "reproduce"}),
                      ("dem.wetlayer", {"wet", "sensor", "layer", "campaign", "campaign_report",
                                        "depth_report"})):
        assert {f"{exp}.{m}" for m in mods} <= set(DEM), exp
    # no experiment module left in the engine's folder
    for m in ("reproduce", "ensemble", "fit", "report", "wet", "layer", "campaign", "sensor"):
        assert f"dem.{m}" not in DEM


@pytest.mark.parametrize("exp,other", [("dem.bed", "dem.wetlayer"), ("dem.wetlayer", "dem.bed")])
def test_an_experiment_never_imports_the_other(exp, other):
    bad = {m: sorted(i for i in imps if i == other or i.startswith(other + "."))
           for m, imps in DEM.items() if m == exp or m.startswith(exp + ".")}
    assert not {m: v for m, v in bad.items() if v}


def test_the_engine_imports_no_experiment_and_kernels_only_their_configuration():
    for m, imps in DEM.items():
        if m.startswith(("dem.bed", "dem.wetlayer")) or m == "dem.cli":
            continue  # the CLI sits on top of everything
        hits = [i for i in imps if i.startswith(("dem.bed", "dem.wetlayer"))]
        assert not hits, (m, hits)
    for m, imps in DEM.items():
        if m.startswith("dem.kernels"):
            outside = [i for i in imps if i.startswith("dem")
                       and not i.startswith(("dem.kernels", "dem.config"))]
            assert not outside, (m, outside)


def test_labkit_never_imports_dem():
    for m, imps in _sources("labkit").items():
        assert not [i for i in imps if i == "dem" or i.startswith("dem.")], m


def _circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of a module graph (depth-first search), or None."""
    state, path = {}, []

    def visit(m):
        state[m] = 1
        path.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                return path[path.index(d):] + [d]
            if d not in state:
                found = visit(d)
                if found:
                    return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_no_import_circle_in_dem():
    graph = {m: _within(imps, DEM) - {m} for m, imps in DEM.items()}
    # a package's __init__ runs before each of its modules: a module "importing" its own
    # package is no circle
    graph = {m: {d for d in ds if not m.startswith(d + ".")} for m, ds in graph.items()}
    circle = _circle(graph)
    assert circle is None, "import circle: " + " -> ".join(circle)


def test_the_circle_check_finds_the_old_layouts_circles():
    """Negative controls: the circles this layout broke (reproduce imported ensemble, whose bed
    task imported reproduce's prepare_bed; campaign_report's depth pages imported depth_report,
    which imports campaign_report) are found, through a third module too."""
    assert _circle({"dem.reproduce": {"dem.ensemble"}, "dem.ensemble": {"dem.reproduce"}})
    assert _circle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _circle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    graph = {m: _within(imps, DEM) - {m} for m, imps in DEM.items()}
    graph["dem.wetlayer.campaign_report"] = graph["dem.wetlayer.campaign_report"] | {
        "dem.wetlayer.depth_report"}
    assert _circle(graph)
