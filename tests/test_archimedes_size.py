"""The Archimedes size study's force split (validation._archimedes_size) on a tiny run."""

import math

import pytest

from validation import _archimedes_size as size
from validation import archimedes
from validation.runs import execute


def test_the_force_split_adds_up_and_reads_a_hydrostatic_gradient(tmp_path):
    # the quick mode's 4 l pinned box for 2 s: the tank is far from settled, but the split is exact
    sc = archimedes.scene(True, part="a", size=4.0, sets={"solver.t_end": 2.0})
    execute(sc, tmp_path / "a", case="test", params={})
    t = size.decompose(tmp_path / "a")
    assert t["t"] == pytest.approx(2.0, abs=0.01)
    # the pressure force is linear in the pressures: the box's half and the fluid's half
    assert t["body_term"] + t["fluid_term"] == pytest.approx(t["pressure"], rel=1e-9)
    assert t["pressure"] + t["viscous"] == pytest.approx(t["total"], rel=1e-12)
    # early on the box particles carry no pressure yet (clamped at 0); the fluid pushes up
    assert t["body_term"] >= 0 and t["fluid_term"] > 0
    # the fluid away from the box holds its weight: dp/dz close to -rho0 g already
    assert t["gradient_over_rho0_g"] == pytest.approx(1.0, abs=0.3)
    assert math.isfinite(t["outer_layer_p_over_hydrostatic"])


def test_run_list_is_checked():
    assert size.parse_run("3:8") == (3, 8.0)
    for bad in ("3", "4:8", "2:-1", "a:b"):
        with pytest.raises(SystemExit, match="--runs"):
            size.parse_run(bad)
