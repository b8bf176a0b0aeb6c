"""The paper's timing table script (quick: the 2D scenes, 20 steps, one run each, one process)."""

import json

from paper_figures import timing
from telesph import Simulation, scenefile


def test_timing_table_counts_the_scenes_it_timed(tmp_path):
    paths = timing.make(tmp_path, quick=True)
    assert all(p.exists() for p in paths)
    rows = json.loads((tmp_path / "timing.json").read_text())["rows"]
    assert [r["scene"] for r in rows] == [f"{name}_2d" for name in timing.PAPER]
    for r in rows:
        P = Simulation(scenefile.load(r["scene"])).particles
        assert r["fluid"] == int((P["phase"] == 0).sum())
        assert r["body"] == int((P["phase"] > 0).sum())
        assert r["per_step_s_1t"] > 0 and r["paper_s"] == timing.PAPER[r["scene"][:-3]]
    table = (tmp_path / "timing.md").read_text()
    assert table.count("\n") == 2 + len(rows)
