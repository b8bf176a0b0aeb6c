"""Each shipped fluid scene, run as shipped (``telesph run NAME``), meets its target,
measured from its own run directory by the defaults study's measurements
(``validation/defaults.py``): the last frame's L2 pressure error of the hydrostatic
columns, the 2D dam break's surge front against Martin & Moyce (1952) and its fastest
particle at every step. The dam breaks are cut at T = t sqrt(2 g / a) = 3.15 (the
front is compared for T <= 3); the full-length speed bound is the study's.
"""

import math

import pytest

from telesph import cli, scenefile
from validation import defaults

T_CUT = 3.15  # Martin & Moyce's time at which the dam-break runs stop


def run_shipped(name: str, out, *sets: str, t_end: float | None = None) -> None:
    argv = ["run", name, "--out", str(out), "--quiet"]
    for item in sets:
        argv += ["--set", item]
    if t_end is not None:
        argv += ["--t-end", repr(t_end)]
    assert cli.main(argv) == 0


def cut_time(name: str) -> float:
    block = scenefile.load(name).fluid[0]
    return T_CUT / math.sqrt(2 * 9.81 / (block.hi[0] - block.lo[0]))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hydrostatic_2d", "hydrostatic_3d"])
def test_shipped_column_last_frame_pressure_within_3_percent(name, tmp_path):
    run_shipped(name, tmp_path)
    m = defaults.measure(name, tmp_path, quick=False)
    assert m["l2_error"] <= defaults.L2_MAX, m
    assert abs(m["slope_over_rho0_g"] - 1.0) < 0.02, m


@pytest.mark.slow
@pytest.mark.parametrize("walls", ["as shipped", "particles"])
def test_shipped_dam_break_2d_front_and_fastest_particle(walls, tmp_path):
    sets = ["output.diagnostics_every=1"]  # the speed of every step; output only
    if walls == "particles":
        sets += [f"{k}={v}" for k, v in defaults.PARTICLE_WALLS.items()]
    run_shipped("dam_break_2d", tmp_path, *sets, t_end=cut_time("dam_break_2d"))
    m = defaults.front_errors(tmp_path)
    assert m["front_mean"] <= defaults.FRONT_MEAN_MAX, m["front_signed"]
    assert m["front_worst"] <= defaults.FRONT_WORST_MAX, m["front_signed"]
    assert m["v_max"] < m["v_bound"], (m["v_max"], m["first_over_t"])
