"""Fig. 3 --quick: the telescopic box's story, checked on the data it plots.

One quick run (``paper_figures.fig3.make(..., quick=True)``, about 20 s of
wall time) for the module; every check reads ``fig3_series.csv``. The phases
come from the CSV's own force column (positive: squeeze, negative: inflate),
so the checks follow whatever schedule the quick version uses.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # paper_figures/ is a folder of the repository, not installed
    sys.path.insert(0, str(ROOT))

from paper_figures import fig3  # noqa: E402
from paper_figures.common import read_csv  # noqa: E402

# a paper figure's whole quick run: long for the quick loop; one worker makes it (conftest)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("fig3")]

WINDOW = 6.0  # s, averaging window for the float, inflated and final heights


def phases(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Boolean masks over the rows for each phase of the schedule, from the force column."""
    t, f = d["t"], d["force"]
    sq, inf = np.flatnonzero(f > 0), np.flatnonzero(f < 0)
    assert len(sq) and len(inf), "the schedule must squeeze and inflate"
    assert t[sq[-1]] < t[inf[0]], "the squeeze must come before the inflation"
    full_sq = np.flatnonzero(f >= 0.99 * f.max())
    full_inf = np.flatnonzero(f <= 0.99 * f.min())
    t_sq0, t_sq1, t_inf0 = t[sq[0]], t[sq[-1]], t[inf[0]]
    return {
        "float": (t >= t_sq0 - WINDOW) & (t < t_sq0),
        "squeezed": (t >= t[full_sq[0]]) & (t <= t[full_sq[-1]]),
        "hold_end": t == t[full_sq[-1]],
        "released": (t > t_sq1) & (t < t_inf0),
        "inflated": (t > t[full_inf[-1]] - WINDOW) & (t <= t[full_inf[-1]]),
        "inflating": (t >= t[full_inf[0]]) & (t <= t[full_inf[-1]]),
        "final": t > t[-1] - WINDOW,
    }


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> tuple[Path, list[Path]]:
    out = tmp_path_factory.mktemp("paper_fig3")
    paths = fig3.make(out, quick=True)
    return out / "fig3_quick", paths


@pytest.fixture(scope="module")
def d(quick) -> dict[str, np.ndarray]:
    return read_csv(quick[0] / "fig3_series.csv")


@pytest.fixture(scope="module")
def ph(d) -> dict[str, np.ndarray]:
    return phases(d)


def test_writes_figure_series_caption_and_run(quick, d):
    folder, paths = quick
    names = {p.name for p in paths}
    assert {"fig3.png", "fig3_series.csv", "fig3_caption.txt", "fig3_provenance.json",
            "run"} <= names
    assert all(p.exists() for p in paths)
    assert (folder / "fig3.png").stat().st_size < 500_000
    assert set(d) >= {"t", "force", "com_height", "volume_ratio", "free_surface"}
    assert len(d["t"]) > 100 and np.all(np.diff(d["t"]) > 0)
    assert list((folder / "run" / "frames").glob("*.vtu"))
    assert next((folder / "run").glob("*.pvd"))
    caption = (folder / "fig3_caption.txt").read_text()
    assert "differ from the paper" in caption and "Quick version" in caption


def test_falls_in_and_floats(d, ph):
    h, fs, top = d["com_height"], d["free_surface"], d["box_top"]
    assert h[0] > fs[0] + 3.0, "the box starts above the water"
    w = ph["float"]
    assert np.all(top[w] > fs[w]), "floating: the box's top sticks out of the water"
    rel = h[w] - fs[w]
    assert -5.0 < rel.mean() < 0.0, f"floating: centre {rel.mean():.2f} m from the surface"
    assert np.ptp(h[w]) < 2.5, f"the float before the squeeze bobs by {np.ptp(h[w]):.2f} m"
    assert abs(d["volume_ratio"][w].mean() - 1.0) < 0.03


# The quick box under the defaults (artificial viscosity 0.5, the hybrid body model) sinks
# 4.35 m at 0.36 m/s while squeezed and rises 2.10 m at 0.13 m/s once released (measured at
# d7682c9); before the body-model study (linear EOS, no artificial viscosity, body-body
# pressure) it sank more than 8 m at more than 1 m/s and rose more than 4 m at 0.3 m/s.
SINK_M, SINK_SPEED, RISE_M, RISE_SPEED = 3.0, 0.2, 1.5, 0.08


def test_squeezed_box_sinks_without_landing(d, ph):
    h, t = d["com_height"], d["t"]
    assert d["volume_ratio"][ph["squeezed"]].max() < 0.5, "the squeeze must shrink the box"
    float_h = h[ph["float"]].mean()
    sunk = h[ph["hold_end"]][0]
    assert sunk < float_h - SINK_M, f"sank only from {float_h:.1f} m to {sunk:.1f} m"
    w = ph["squeezed"]
    slope = np.polyfit(t[w], h[w], 1)[0]
    assert slope < -SINK_SPEED, f"sinking at {slope:.2f} m/s while squeezed"
    assert d["box_bottom"].min() > 2.0, "the squeeze must be released before the box lands"


def test_released_box_recovers_and_rises(d, ph):
    h, t = d["com_height"], d["t"]
    w = np.flatnonzero(ph["released"])
    assert np.all(d["volume_ratio"][w[len(w) // 4:]] > 0.9), "released: back to its size"
    low = int(w[np.argmin(h[w])])
    assert h[w[-1]] > h[low] + RISE_M, f"rose only from {h[low]:.1f} m to {h[w[-1]]:.1f} m"
    after = w[w > low]
    assert np.polyfit(t[after], h[after], 1)[0] > RISE_SPEED


def test_inflated_box_rides_higher(d, ph):
    h, fs = d["com_height"], d["free_surface"]
    assert d["volume_ratio"][ph["inflating"]].min() > 1.15, "the inflation must swell the box"
    fl, inf, fin = ph["float"], ph["inflated"], ph["final"]
    assert np.all(d["box_top"][inf] > fs[inf]), "the inflated box has risen to the surface"
    gain = (h[inf] - fs[inf]).mean() - (h[fl] - fs[fl]).mean()
    assert gain > 0.7, f"inflated box rides only {gain:.2f} m higher than floating at rest"
    assert h[inf].mean() > h[fin].mean() + 0.5, "and higher than after its release"


def test_released_again_settles_back(d, ph):
    h, fs = d["com_height"], d["free_surface"]
    fin, fl = ph["final"], ph["float"]
    assert abs(d["volume_ratio"][fin].mean() - 1.0) < 0.03
    assert np.ptp(h[fin]) < 1.0, f"still moving by {np.ptp(h[fin]):.2f} m at the end"
    assert np.all(d["box_top"][fin] > fs[fin]) and np.all(h[fin] < fs[fin]), "floats"
    back = h[fin].mean() - h[fl].mean()
    assert abs(back) < 1.0, f"settled {back:+.2f} m from the first float"


def test_story_recorded_and_told(quick):
    """The story (paper_figures.fig3.story) as the script recorded it: in the provenance,
    from its phase numbers, and in the caption; every check passes on the quick run."""
    import json

    folder, _ = quick
    prov = json.loads((folder / "fig3_provenance.json").read_text())
    assert prov["story"] == fig3.story(prov["phases"], quick=True)
    missed = {k: round(c["value"], 3) for k, c in prov["story"].items() if not c["passed"]}
    assert not missed, missed
    assert "Story checks (7 of 7 pass" in (folder / "fig3_caption.txt").read_text()
