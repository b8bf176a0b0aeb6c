"""Sweeps: grid expansion, refusal before running, diverged variants, resume, Dask = local."""

import json
import math
import subprocess
import sys

import meshio
import numpy as np
import pytest
from conftest import TINY

from telesph.scene import SceneError
from telesph.sweep import (
    Variant,
    expand_grid,
    parse_grid,
    read_table,
    run_sweep,
    split_values,
)

# A pinned one-layer sheet under a block of fluid: the leak and body-height metrics apply.
SHEET = TINY.replace("lo = [0.0, 0.0]\nhi = [0.2, 0.4]", "lo = [0.2, 0.3]\nhi = [0.6, 0.5]") + """
[[body]]
shape = "sheet"
spacing = 0.02
center = [0.4, 0.2]
size = [0.8, 0.0]
pin = "rim"
k = 2000.0
d = 5.0
ldens = "body_fluid"
[output]
frame_interval = 0.01
"""
TIMING = ("wall_s", "particle_steps_per_s")


def same(a, b) -> bool:
    """Rows equal, NaN equal to NaN (as JSON text)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def untimed(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def picky(run):
    """A metric that fails on viscous runs (a worker imports it from this module)."""
    if run.scene.material.viscosity > 0:
        raise ValueError("picky metric refuses viscous runs")
    return {"picky": 1.0}


def calm(run):
    return {"picky": 2.0}


@pytest.fixture(scope="module")
def tiny_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenes") / "tiny.toml"
    path.write_text(TINY + "[output]\nframe_interval = 0.02\n")
    return path


GRID = {"solver.dt": ["0.0004", "0.004"], "material.viscosity": [0.0, 0.1]}
SETS = ("solver.force_dt=true", "solver.t_end=0.1")


@pytest.fixture(scope="module")
def swept(tiny_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    res = run_sweep(str(tiny_file), GRID, out, sets=SETS, workers=2, threads=1,
                    progress=False)
    return res


def test_split_values_keeps_arrays_and_quoted_commas():
    assert split_values("1,2.5, 3") == ["1", "2.5", "3"]
    assert split_values("[0.0, 1.0],[2.0, 3.0]") == ["[0.0, 1.0]", "[2.0, 3.0]"]
    assert split_values('"a,b",off') == ['"a,b"', "off"]


def test_parse_grid_refuses_malformed_items():
    assert parse_grid(["body[0].layers=1,2,3"]) == {"body[0].layers": ["1", "2", "3"]}
    for bad, part in (["solver.cfl"], "KEY=V1,V2"), (["solver.cfl=0.1,"], "non-empty"), \
            (["solver.cfl=0.1", "solver.cfl=0.2"], "swept twice"):
        with pytest.raises(SceneError, match=part):
            parse_grid(bad)


def test_expand_grid_product_zip_and_repeat():
    grid = {"a": [1, 2, 3], "b": ["x", "y"]}
    prod = expand_grid(grid)
    assert [v.values for v in prod] == [(("a", str(i)), ("b", s)) for i in (1, 2, 3)
                                        for s in ("x", "y")]
    assert len({v.name for v in prod}) == 6
    zipped = expand_grid({"a": [1, 2], "b": [True, 0.5]}, zipped=True)
    assert [v.sets for v in zipped] == [["a=1", "b=true"], ["a=2", "b=0.5"]]
    rep = expand_grid({"a": [1, 2]}, repeat=3)
    assert len(rep) == 6 and len({v.name for v in rep}) == 6
    assert {v.rep for v in rep} == {0, 1, 2}
    with pytest.raises(SceneError, match="a has 3, b has 2"):
        expand_grid(grid, zipped=True)
    with pytest.raises(SceneError, match="given twice"):
        expand_grid({"a": [1, 1]})
    # zipped, a key may repeat a value, but not a whole variant
    assert len(expand_grid({"a": [1, 1], "b": [2, 3]}, zipped=True)) == 2
    with pytest.raises(SceneError, match="variant is given twice: a=1, b=2"):
        expand_grid({"a": [1, 1], "b": [2, 2]}, zipped=True)
    with pytest.raises(SceneError, match="at least one"):
        expand_grid({})


def test_variant_names_are_safe_directory_names():
    v = Variant((("body[0].ldens", '"off"'), ("domain.lo", "[0.0, 1.0]")))
    assert "/" not in v.name and " " not in v.name and '"' not in v.name
    assert v.name == "body0.ldens=off__domain.lo=0.0,1.0"
    long = Variant(tuple((f"key{i}", "x" * 20) for i in range(8)))
    assert len(long.name) <= 120


@pytest.mark.parametrize("grid, named", [
    ({"solver.cfl": [0.2, 0.4], "solver.cfll": [1]}, "solver.cfll"),
    ({"solver.cfl": [0.2, 5.0]}, "solver.cfl=5.0"),
    ({"body[0].k": [1.0]}, "body[0]"),
])
def test_bad_key_or_value_is_refused_before_anything_runs(tiny_file, tmp_path, grid, named):
    with pytest.raises(SceneError, match=named.replace("[", r"\[").replace("]", r"\]")):
        run_sweep(str(tiny_file), grid, tmp_path / "s", progress=False)
    assert not (tmp_path / "s").exists()


def test_diverged_variant_is_recorded_and_the_rest_finish(swept):
    rows = {r["variant"]: r for r in swept.rows}
    assert len(rows) == 4
    for name, r in rows.items():
        if "solver.dt=0.004" in name:
            assert r["status"] == "diverged" and "diverged at step" in r["error"]
        else:
            assert r["status"] == "completed" and r["error"] is None
            assert r["t_reached"] == pytest.approx(0.1)
            assert r["steps"] == pytest.approx(250)
    # nothing non-finite was left behind: a diverged run keeps its last good state
    assert all(r["finite_state"] == 1.0 for r in rows.values())
    assert all(r["finite_diagnostics"] == 1.0 for r in rows.values())
    # the runs are real: viscosity slows the falling column down
    ke = {r["material.viscosity"]: r["kinetic_final"] for r in rows.values()
          if r["status"] == "completed"}
    assert ke["0.1"] < ke["0.0"]
    # each variant's run.json names its overrides
    for r in swept.rows:
        info = json.loads((swept.out / r["variant"] / "run.json").read_text())
        assert info["sweep"]["grid"] == {k: r[k] for k in GRID}
        assert all(s in info["overrides"] for s in SETS)
        assert "solver.threads=1" in info["overrides"]


def test_table_has_a_column_per_override_and_metric(swept):
    rows = read_table(swept.table)
    assert [r["variant"] for r in rows] == [r["variant"] for r in swept.rows]
    header = swept.table.read_text().splitlines()[0].split(",")
    assert header[:4] == ["variant", "rep", "solver.dt", "material.viscosity"]
    for col in ("status", "error", "leaked_peak", "energy_final", "max_density_error_peak",
                "wall_s", "particle_steps_per_s"):
        assert col in header
    ok = [r for r in rows if r["status"] == "completed"]
    assert all(math.isnan(r["leaked_peak"]) for r in rows)  # no sheet body: not applicable
    assert all(r["particle_steps_per_s"] > 0 for r in ok)
    meta = json.loads((swept.out / "sweep.json").read_text())
    assert meta["grid"] == {"solver.dt": ["0.0004", "0.004"],
                            "material.viscosity": ["0.0", "0.1"]}
    assert meta["variants"] == meta["finished"] == 4
    assert swept.plot.stat().st_size > 0


def test_rerun_skips_finished_variants(swept, tiny_file):
    stamps = {r["variant"]: (swept.out / r["variant"] / "run.json").stat().st_mtime_ns
              for r in swept.rows}
    again = run_sweep(str(tiny_file), GRID, swept.out, sets=SETS, workers=2, threads=1,
                      progress=False)
    assert same(again.rows, swept.rows)
    for name, stamp in stamps.items():
        assert (swept.out / name / "run.json").stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_extending_t_end_resumes_from_checkpoints_bitwise(tiny_file, tmp_path):
    grid = {"material.viscosity": [0.1]}
    short = run_sweep(str(tiny_file), grid, tmp_path / "a", sets=("solver.t_end=0.05",),
                      workers=1, threads=1, progress=False)
    assert short.rows[0]["t_reached"] == pytest.approx(0.05, rel=0.05)
    longer = run_sweep(str(tiny_file), grid, tmp_path / "a", sets=("solver.t_end=0.05",),
                       t_end=0.1, workers=1, threads=1, progress=False)
    fresh = run_sweep(str(tiny_file), grid, tmp_path / "b", sets=("solver.t_end=0.05",),
                      t_end=0.1, workers=1, threads=1, progress=False)
    name = longer.rows[0]["variant"]
    info = json.loads((tmp_path / "a" / name / "run.json").read_text())
    assert info["resumed_from_step"] is not None and info["resumed_from_step"] > 0
    a = meshio.read(sorted((tmp_path / "a" / name / "frames").glob("frame_*.vtu"))[-1])
    b = meshio.read(sorted((tmp_path / "b" / name / "frames").glob("frame_*.vtu"))[-1])
    assert np.array_equal(a.points, b.points)
    assert same(untimed(longer.rows), untimed(fresh.rows))


@pytest.mark.slow
def test_a_failing_variant_is_a_row_and_is_rerun_next_time(tiny_file, tmp_path):
    grid = {"material.viscosity": [0.0, 0.1]}
    kw = dict(sets=("solver.t_end=0.01",), workers=1, threads=1, progress=False)
    res = run_sweep(str(tiny_file), grid, tmp_path, metrics={"picky": picky}, **kw)
    by = {r["material.viscosity"]: r for r in res.rows}
    assert by["0.0"]["status"] == "completed" and by["0.0"]["picky"] == 1.0
    assert by["0.1"]["status"] == "failed" and "picky metric refuses" in by["0.1"]["error"]
    assert "Traceback" in (tmp_path / by["0.1"]["variant"] / "error.txt").read_text()
    again = run_sweep(str(tiny_file), grid, tmp_path, metrics={"picky": calm}, **kw)
    assert [r["status"] for r in again.rows] == ["completed", "completed"]
    assert [r["picky"] for r in again.rows] == [1.0, 2.0]  # only the failed one ran again
    with pytest.raises(SceneError, match="importable"):
        run_sweep(str(tiny_file), grid, tmp_path / "c", metrics={"x": lambda r: {}}, **kw)


@pytest.mark.slow
def test_a_directory_of_another_scene_is_refused(tiny_file, tmp_path):
    grid = {"material.viscosity": [0.1]}
    run_sweep(str(tiny_file), grid, tmp_path, sets=("solver.t_end=0.01",), workers=1,
              threads=1, progress=False)
    with pytest.raises(SceneError, match="another scene"):
        run_sweep(str(tiny_file), grid, tmp_path, sets=("solver.t_end=0.01",
                                                        "material.rest_density=900.0"),
                  workers=1, threads=1, progress=False)


def test_sheet_metrics_leaks_and_body_height(tmp_path):
    scene = tmp_path / "sheet.toml"
    scene.write_text(SHEET)
    res = run_sweep(str(scene), {"body[0].k": [2000.0]}, tmp_path / "s",
                    sets=("solver.t_end=0.05",), workers=1, threads=1, progress=False)
    r = res.rows[0]
    assert r["status"] == "completed", r["error"]
    assert r["leaked_peak"] == 0.0 and r["leaked_final"] == 0.0  # fluid is above the sheet
    assert math.isnan(r["t_on_floor"])  # 0.2 m = 10 spacings above the floor
    last = meshio.read(sorted((res.out / r["variant"] / "frames").glob("frame_*.vtu"))[-1])
    body = np.asarray(last.point_data["phase"]) == 1
    assert r["body1_com_z_final"] == pytest.approx(float(last.points[body, 1].mean()))
    assert r["body1_com_z_min"] <= r["body1_com_z_final"] <= r["body1_com_z_max"]
    assert (res.out / "sweep_series.png").stat().st_size > 0


def test_cli_sweep_and_its_refusal(tiny_file, tmp_path):
    cli = [sys.executable, "-m", "telesph.cli", "sweep", str(tiny_file), "--quiet",
           "--workers", "1", "--threads", "1", "--set", "solver.t_end=0.01"]
    bad = subprocess.run([*cli, "--grid", "material.viscosty=0.1", "--out", str(tmp_path / "x")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "material.viscosty" in bad.stderr and "viscosity" in bad.stderr
    ok = subprocess.run([*cli, "--grid", "solver.cfl=0.2,0.4", "--out", str(tmp_path / "y"),
                         "--metric", "cost"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert "2 completed" in ok.stdout
    header = (tmp_path / "y" / "sweep.csv").read_text().splitlines()[0].split(",")
    assert "solver.cfl" in header and "wall_s" in header and "leaked_peak" not in header


@pytest.mark.slow  # the optional dask extra
def test_dask_gives_the_same_table_as_the_local_pool(swept, tiny_file, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = run_sweep(str(tiny_file), GRID, tmp_path, sets=SETS, dask=cluster.scheduler_address,
                        progress=False)
    assert same(untimed(res.rows), untimed(swept.rows))
