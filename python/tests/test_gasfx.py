"""The Python module against the CLI it wraps: same bits, same errors, fields laid out
as documented. Run: pip install ./python pytest && pytest python/tests"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import gasfx

REPO = Path(__file__).resolve().parents[2]
JET = REPO / "graphs" / "jet.ron"


def cli():
    """The gasfx binary: $GASFX_BIN, else the repository's build, else PATH."""
    for c in (os.environ.get("GASFX_BIN"), REPO / "target/debug/gasfx", REPO / "target/release/gasfx", shutil.which("gasfx")):
        if c and Path(c).is_file():
            return str(c)
    if os.environ.get("GASFX_REQUIRE_CLI"):
        pytest.fail("the gasfx binary is required (cargo build) but was not found")
    pytest.skip("no gasfx binary (cargo build)")


def test_load_edit_and_check_a_graph():
    g = gasfx.load(JET)
    assert g.name == "jet" and g.frames == (1, 100)
    assert ("drag", "drag") in g.nodes
    h = g.copy()
    g.set("drag.kd", 2.5).set("emitter.direction", (0.0, 1.0, 0.1)).set("grid.advection", "semi_lagrangian")
    g.set("emitter.rate", {"keys": [(1, 20), (30, 80, "smooth")]})
    text = g.to_ron()
    assert '"kd": 2.5' in text and '"semi_lagrangian"' in text and "keys" in text
    assert '"kd": 2.5' not in h.to_ron(), "a copy is independent"
    schedule = g.check(scale=0.25)
    assert "schedule for `jet`" in schedule and "keyed emitter.rate" in schedule
    assert gasfx.ron((1, 2.5, True)) == "(1, 2.5, true)"


def test_errors_carry_file_line_node_and_hint():
    with pytest.raises(gasfx.GraphError) as e:
        gasfx.load(REPO / "tests" / "broken" / "bad_choice.ron")
    err = e.value
    assert err.file.endswith("bad_choice.ron")
    assert err.line is not None and err.line > 1 and err.column is not None
    assert err.node == "grid" and err.param == "advection"
    assert "one of" in err.hint and "sideways" in str(err)
    with pytest.raises(gasfx.GraphError) as e:
        gasfx.load(JET).set("drag.kd", -1.0)
    assert e.value.node == "drag" and e.value.param == "kd" and "out of range" in str(e.value)
    with pytest.raises(gasfx.GraphError) as e:
        gasfx.load(JET).set("nosuch.kd", 1.0)
    assert "no node `nosuch`" in str(e.value)
    with pytest.raises(gasfx.GraphError) as e:
        gasfx.parse("(version: 5, name: \"x\",\n  nodes: [oops])", "inline.ron")
    assert e.value.file == "inline.ron" and e.value.line == 2
    with pytest.raises(ValueError):
        gasfx.Simulation(gasfx.load(JET), scale=0.0)


def test_fields_are_laid_out_as_documented():
    sim = gasfx.Simulation(gasfx.load(JET), scale=0.25)
    assert sim.frame == 0 and sim.stats() is None
    for _ in range(6):
        stats = sim.step()
    assert sim.frame == 6 and stats["frame"] == 6 and sim.stats() == stats
    grid = sim.grid
    nx, ny, nz = grid["dims"]
    d = sim.field("density")
    assert d.dtype == np.float32 and d.shape == (nx, ny, nz)
    # the frame's smoke_total is the merged density's sum times dx³
    assert np.isclose(d.astype(np.float64).sum() * grid["dx"] ** 3, stats["smoke_total"], rtol=1e-9)
    # the Jet's nozzle is at the bottom centre of the box, blowing up (+y): the smoke
    # lies above it and the gas there moves up
    i, j, k = np.unravel_index(np.argmax(d), d.shape)
    assert abs(i - nx / 2) < nx / 4 and abs(k - nz / 2) < nz / 4 and j < ny / 2
    v = sim.field("velocity")
    assert v.shape == (nx, ny, nz, 3)
    w = d / d.sum()
    up, side = (w * v[..., 1]).sum(), abs((w * v[..., 0]).sum()) + abs((w * v[..., 2]).sum())
    assert up > 0.1 and up > 3 * side, (up, side)
    assert set(sim.fields) >= {"density", "temperature", "grid.smoke", "velocity", "solid"}
    assert sim.field("solid").max() == 0.0
    with pytest.raises(ValueError, match="no field `flame`"):
        sim.field("flame")


def test_a_frame_is_the_cli_frame_to_the_bit(tmp_path):
    out = tmp_path / "cli"
    subprocess.run(
        [cli(), "run", str(JET), "--scale", "0.25", "--frames", "1-3", "--no-render", "--no-checkpoints", "--quiet", "--out", str(out)],
        check=True,
    )
    lines = [json.loads(l) for l in (out / "stats.jsonl").read_text().splitlines()]
    for threads in (1, 2):
        sim = gasfx.Simulation(gasfx.load(JET), scale=0.25, threads=threads)
        hashes = [sim.step()["density_hash"] for _ in range(3)]
        assert hashes == [l["density_hash"] for l in lines], f"{threads} threads"
    records = gasfx.run(gasfx.load(JET), frames=(2, 3), out=tmp_path / "py", scale=0.25, render=False, checkpoints=False)
    assert [r["density_hash"] for r in records] == [l["density_hash"] for l in lines[1:]]


def test_run_reports_progress_stops_and_resumes(tmp_path):
    g = gasfx.load(JET)
    seen = []

    def stop_after_two(frame, last, stats):
        seen.append((frame, last, None if stats is None else stats["frame"]))
        return frame < 2

    first = gasfx.run(g, frames=(1, 4), out=tmp_path / "a", progress=stop_after_two, scale=0.25, render=False)
    assert seen == [(1, 4, 1), (2, 4, 2)] and len(first) == 2
    rest = gasfx.run(g, frames=(1, 4), out=tmp_path / "a", resume=True, scale=0.25, render=False)
    whole = gasfx.run(g, frames=(1, 4), out=tmp_path / "b", scale=0.25, render=False, checkpoints=False)
    assert [r["density_hash"] for r in rest] == [r["density_hash"] for r in whole[2:]]
    stats = [json.loads(l) for l in (tmp_path / "a" / "stats.jsonl").read_text().splitlines()]
    assert [s["frame"] for s in stats] == [1, 2, 3, 4]

    def fails(frame, last, stats):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        gasfx.run(g, frames=(1, 3), out=tmp_path / "c", progress=fails, scale=0.25, render=False)


def test_outputs_checkpoints_and_simulation_errors(tmp_path):
    g = gasfx.load(JET).set("render.width", 32).set("render.height", 18)
    sim = gasfx.Simulation(g, scale=0.25)
    sim.step()
    sim.step()
    sim.write_outputs(tmp_path)
    assert (tmp_path / "frames" / "beauty.0002.png").stat().st_size > 0
    state = sim.checkpoint(tmp_path)
    after = sim.step()["density_hash"]
    again = gasfx.Simulation(g, scale=0.25)
    assert again.restore(state) == 2 and again.step()["density_hash"] == after
    other = gasfx.Simulation(g, scale=0.5)
    with pytest.raises(gasfx.SimulationError, match="different graph, resolution"):
        other.restore(state)


def test_fire_fields():
    sim = gasfx.Simulation(gasfx.load(REPO / "graphs" / "explosion.ron"), scale=0.25)
    for _ in range(3):
        sim.step()
    assert {"flame", "soot", "fuel", "grid.flame"} <= set(sim.fields)
    flame, soot, t = sim.field("flame"), sim.field("soot"), sim.field("temperature")
    assert flame.max() > 0 and soot.max() > 0 and t.max() > 100.0
    assert flame.shape == soot.shape == sim.field("density").shape
