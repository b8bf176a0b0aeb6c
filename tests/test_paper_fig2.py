"""Fig. 2 --quick (the 2D membrane): the story checked on the data, not the picture.

The membrane sags into a bag and, with L^dens, holds the fluid; the
conventional model (L^dens off) leaks. Numbers are read from the figure's
CSV and cross-checked against its run directories.
"""

import json

import numpy as np
import pytest

from paper_figures import fig2
from paper_figures.common import frames, read_csv
from telesph.metrics import SheetLeakCounter

# a paper figure's whole quick run: long for the quick loop; one worker makes it (conftest)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("fig2")]

STEM = fig2.SETUP_2D.stem


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig2")
    paths = fig2.make(out, quick=True)
    return out, paths


@pytest.fixture(scope="module")
def series(made):
    out, _ = made
    return read_csv(out / f"{STEM}_leaks.csv")


@pytest.fixture(scope="module")
def prov(made):
    out, _ = made
    return json.loads((out / f"{STEM}.json").read_text())


def test_files(made):
    out, paths = made
    for name in (f"{STEM}.png", f"{STEM}_leaks.csv", f"{STEM}_caption.txt", f"{STEM}.json"):
        assert out / name in paths and (out / name).stat().st_size > 0
    assert (out / f"{STEM}.png").stat().st_size < 500_000
    for model in fig2.MODELS:
        run = out / STEM / model
        assert run in paths
        assert (run / "run.json").exists() and next(run.glob("*.pvd"))
        assert len(list((run / "frames").glob("*.vtu"))) > 10


def test_membrane_sags_and_stretches(series):
    n = len(series["t"])
    assert n > 20 and series["t"][-1] > 0.9 * fig2.scene_params(fig2.SETUP_2D)["t_end"]
    for model in fig2.MODELS:
        sag = series[f"sag_{model}"]
        assert sag[0] == pytest.approx(0.0, abs=1e-6)
        assert sag.max() > 10.0, (model, sag.max())  # the membrane became a bag (m)
        stretch = series[f"stretch_{model}"]
        assert stretch.max() > 1.3, (model, stretch.max())


def test_method_holds_conventional_leaks(series, prov):
    n_fluid = prov["models"]["method"]["n_fluid"]
    method = series["leaked_method"].max()
    conventional = series["leaked_conventional"].max()
    assert method <= 0.001 * n_fluid, method
    assert conventional > 0.01 * n_fluid, conventional
    assert conventional > 10 * method, (conventional, method)
    assert prov["models"]["method"]["max_leaked"] == method
    assert prov["models"]["conventional"]["max_leaked"] == conventional


def test_method_fluid_sits_in_the_bag(made):
    """With L^dens the fluid sank with the membrane (it is in the bag, not lost)."""
    out, _ = made
    last = list(frames(out / STEM / "method"))[-1]
    first = next(frames(out / STEM / "method"))
    rest_level = first.points[first.phase > 0, 1].max()  # the membrane's top at t = 0
    fluid = last.points[last.phase == 0, 1]
    assert len(fluid) == np.count_nonzero(first.phase == 0)
    assert np.mean(fluid < rest_level) > 0.5


def test_csv_is_the_run_data(made, series):
    """The last leaked counts recomputed from the run directories' last frames."""
    out, _ = made
    for model in fig2.MODELS:
        every = list(frames(out / STEM / model))
        first, last = every[0], every[-1]
        counter = SheetLeakCounter(first.fields["id"], first.phase, first.points[:, :2], 1,
                                   0.5, 0.0, fig2.MARGIN, 1.0, 1.0)
        for f in every:
            through, rim, _ = counter.count(f.fields["id"], f.phase, f.points[:, :2])
        assert len(through) + len(rim) == series[f"leaked_{model}"][-1]
        assert last.t == pytest.approx(series["t" if model == "method" else "t_conventional"][-1])


def test_caption_names_deviations(made, prov):
    out, _ = made
    text = (out / f"{STEM}_caption.txt").read_text()
    assert "30 N/m" in text and "k = 2e5 N/m" in text and "gravity" in text
    assert prov["caption"].strip() == text.strip()
    assert len(prov["deviations_from_paper"]) >= 4


def test_story_recorded_and_told(made, prov):
    """The story (paper_figures.fig2.story) as the script recorded it, every check passing."""
    out, _ = made
    assert prov["story"] == fig2.story(prov["models"])
    missed = {k: c["value"] for k, c in prov["story"].items() if not c["passed"]}
    assert not missed, missed
    assert "Story checks (5 of 5 pass" in (out / f"{STEM}_caption.txt").read_text()
