"""Fig. 5 --quick: the jellyfish swims up in response to its pulses, checked on its data.

One quick run pair (``paper_figures.fig5.make(..., quick=True)``: jellyfish_2d
to t = 14 s, two pulses, and its force-0 control; about 2 minutes of wall
time on one thread) for the module; every check reads ``fig5_series.csv``.
The pulses come from the CSV's own force column, so the checks follow
whatever schedule the quick version uses.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # paper_figures/ is a folder of the repository, not installed
    sys.path.insert(0, str(ROOT))

from paper_figures import fig5  # noqa: E402
from paper_figures.common import read_csv  # noqa: E402

pytestmark = pytest.mark.slow  # a paper figure's whole quick run: long for the quick loop


def pulse_windows(d: dict[str, np.ndarray]) -> list[tuple[int, int]]:
    """(first, last) row of every run of rows with the muscle's force on."""
    on = (d["force"] > 0).astype(int)
    edges = np.diff(np.concatenate([[0], on, [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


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


def test_at_least_two_pulses(data):
    wins = pulse_windows(data)
    assert len(wins) >= 2
    t = data["t"]
    for a, b in wins:
        assert t[b] - t[a] >= 0.8, "a pulse must last about its duration in frames"


def test_bell_moves_up_during_pulses(data):
    """Mean upward velocity during pulses well above that between pulses, and each pulse strokes up.
    """
    t, v, h, f = data["t"], data["velocity_pulsed"], data["height_pulsed"], data["force"]
    on = f > 0
    after_first = t >= t[on][0]
    during, between = v[on].mean(), v[~on & after_first].mean()
    assert during > 0.3, f"mean bell velocity during pulses {during:+.2f} m/s"
    assert during > between + 0.3, f"during {during:+.2f} vs between {between:+.2f} m/s"
    for a, b in pulse_windows(data):
        stroke = h[a:b + 2].max() - h[a]
        assert stroke > 0.4, f"pulse at t = {t[a]:g} s: stroke {stroke:+.2f} m"
        assert v[a:b + 1].max() > 0.8, f"pulse at t = {t[a]:g} s: no upward stroke"


def test_pulsed_bell_ends_above_control(data):
    t, h, hc, f = data["t"], data["height_pulsed"], data["height_control"], data["force"]
    first = np.flatnonzero(f > 0)[0]
    assert abs(h[first] - hc[first]) < 0.05, "the runs must be identical until the first pulse"
    gain = h[-1] - h[first]
    margin = h[-1] - hc[-1]
    assert gain > 0.5, f"the pulsed bell rose only {gain:+.2f} m from the first pulse"
    assert margin > 0.5, f"pulsed minus control at the end: {margin:+.2f} m"
    assert hc[-1] <= hc[first] + 0.1, "the control (force 0) must not rise"
    # the bell keeps height over every whole cycle (height at the next pulse's start)
    starts = [a for a, _ in pulse_windows(data)] + [len(t) - 1]
    kept = np.diff(h[starts])
    assert np.all(kept > 0.0), f"height kept per cycle {np.round(kept, 2)} m"


def test_jet_under_the_bell_during_pulses(data):
    t, jet, jc, f = data["t"], data["jet_velocity"], data["jet_velocity_control"], data["force"]
    on = f > 0
    after_first = t >= t[on][0]
    assert jet[on].mean() < -0.3, f"mean fluid velocity under the opening {jet[on].mean():+.2f}"
    assert jet[on].mean() < jet[~on & after_first].mean() - 0.3
    for a, b in pulse_windows(data):
        assert jet[a:b + 1].min() < -0.6, f"pulse at t = {t[a]:g} s: no jet"
    # no such jet in the control over the same frames
    assert jc[on].mean() > -0.2, f"control: {jc[on].mean():+.2f} m/s under the opening"
