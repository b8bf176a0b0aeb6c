"""Every shipped scene loads, plans and runs a few steps without diverging."""

import numpy as np
import pytest

from telesph import Simulation, scenefile

PAPER = ["membrane_2d", "membrane_3d", "telescopic_box_2d", "telescopic_box_3d",
         "jellyfish_2d", "jellyfish_3d"]


def test_all_paper_scenes_are_shipped():
    missing = [name for name in PAPER if name not in scenefile.builtin_names()]
    assert not missing, f"scenes not shipped yet: {missing}"


@pytest.mark.parametrize("name", scenefile.builtin_names())
def test_builtin_scene_runs(name):
    sim = Simulation(scenefile.load(name))
    text = sim.describe_plan()
    assert name in text
    sim.run(steps=3)
    P = sim.particles
    assert np.isfinite(P["x"]).all() and np.isfinite(P["v"]).all()
    assert sim.t > 0
    if sim.scene.body:
        assert sim.bodies.springs > 0
        assert np.all(P["ldens"][P["phase"] > 0] > 0)
