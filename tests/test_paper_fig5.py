"""Fig. 5 --quick: the jellyfish swims up in response to its pulses, checked on its data.

One quick run pair (``paper_figures.fig5.make(..., quick=True)``: jellyfish_2d
to t = 14 s, two pulses, and its force-0 control; about 2 minutes of wall
time on one thread) for the module; every check reads ``fig5_series.csv``.
The pulses come from the CSV's own force column, so the checks follow
whatever schedule the quick version uses.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # paper_figures/ is a folder of the repository, not installed
    sys.path.insert(0, str(ROOT))

from paper_figures import fig5  # noqa: E402
from paper_figures.common import read_csv  # noqa: E402

# a paper figure's whole quick run: long for the quick loop; one worker makes it (conftest)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("fig5")]


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> tuple[Path, list[Path]]:
    out = tmp_path_factory.mktemp("fig5")
    paths = fig5.make(out, quick=True)
    return out / "fig5_quick", paths


@pytest.fixture(scope="module")
def data(made) -> dict[str, np.ndarray]:
    return read_csv(made[0] / "fig5_series.csv")


def test_outputs(made):
    d, paths = made
    for name in ("fig5.png", "fig5_series.csv", "fig5_caption.txt", "fig5_provenance.json"):
        assert (d / name).is_file() and (d / name) in paths
    assert (d / "fig5.png").stat().st_size < 500_000
    for run in ("pulsed", "control"):
        assert list((d / run / "frames").glob("*.vtu")), f"{run}: no frames"
        assert (d / run) in paths
    text = (d / "fig5_caption.txt").read_text()
    assert "POV-Ray metaballs" in text and "k = 1e6 N/m" in text


def test_series_columns(data):
    for name in ("t", "force", "height_pulsed", "velocity_pulsed", "jet_velocity",
                 "height_control"):
        assert name in data and np.all(np.isfinite(data[name])), name
    dt = np.diff(data["t"])
    assert dt.max() <= 0.15, "frames must resolve a 1 s pulse"


def test_story_recorded_and_told(made, data):
    """The story (paper_figures.fig5.story) as the script recorded it in the provenance and
    the caption, equal to the checks on the CSV, and every check passes."""
    d, _ = made
    prov = json.loads((d / "fig5_provenance.json").read_text())
    assert prov["story"] == fig5.story(data)
    missed = {k: round(c["value"], 3) for k, c in prov["story"].items() if not c["passed"]}
    assert not missed, missed
    assert "Story checks (12 of 12 pass" in (d / "fig5_caption.txt").read_text()


def test_each_pulse_lasts_its_duration(data):
    t = data["t"]
    for a, b in fig5.pulse_windows(data["force"]):
        assert t[b] - t[a] >= 0.8, "a pulse must last about its duration in frames"

