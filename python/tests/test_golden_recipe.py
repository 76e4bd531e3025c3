"""docs/pipeline.md's golden-test recipe, and a test that it catches a change."""

import json
import os
from pathlib import Path

import pytest

import gasfx

REPO = Path(__file__).resolve().parents[2]

# --- the recipe (docs/pipeline.md): copy from here -------------------------------------
FIGURES = {"particles": None, "converted": None, "smoke_total": 4, "kinetic_energy": 4}


def figures(graph, frames=5, scale=0.25):
    sim = gasfx.Simulation(graph if isinstance(graph, gasfx.Graph) else gasfx.load(graph), scale=scale)
    rows = [sim.step() for _ in range(frames)]
    return [{k: (r[k] if d is None else float(f"{r[k]:.{d - 1}e}")) for k, d in FIGURES.items()} for r in rows]


def golden(graph, goldens):
    """Compares `graph`'s figures with goldens/<name>.json (written where missing or with
    GASFX_UPDATE_GOLDENS=1)."""
    name = graph.name if isinstance(graph, gasfx.Graph) else Path(graph).stem
    path = Path(goldens) / f"{name}.json"
    got = figures(graph)
    if os.environ.get("GASFX_UPDATE_GOLDENS") or not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(got, indent=1))
    assert got == json.loads(path.read_text()), f"{name} changed: GASFX_UPDATE_GOLDENS=1 after review"
# --- end of the recipe -----------------------------------------------------------------


@pytest.mark.parametrize("name", ["jet", "arch"])
def test_the_recipe_passes_unchanged_graphs_and_catches_a_change(tmp_path, name, monkeypatch):
    monkeypatch.delenv("GASFX_UPDATE_GOLDENS", raising=False)
    graph = REPO / "graphs" / f"{name}.ron"
    golden(graph, tmp_path)  # first run: writes the golden
    golden(graph, tmp_path)  # second: the same figures
    changed = gasfx.load(graph).set("grid.vorticity", 0.3)
    with pytest.raises(AssertionError, match=f"{name} changed"):
        golden(changed, tmp_path)
    assert len(json.loads((tmp_path / f"{name}.json").read_text())) == 5


def test_the_wedge_study_of_the_docs_runs(monkeypatch):
    monkeypatch.chdir(REPO)
    monkeypatch.syspath_prepend(str(REPO / "docs"))
    import pipeline_wedge

    res = pipeline_wedge.study([2.0, 5.0], frames=4, scale=0.25)
    for spread, counts in res.values():
        assert len(counts) == 4 and counts[-1] > 0
        assert spread == spread  # a number (not NaN)
