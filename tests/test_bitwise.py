"""Behaviour preserved: every built-in scene and option probe ends bitwise as recorded.

``tests/data/bitwise_states.json`` holds the hashes of each case's state after
a few steps (see ``tests/bitwise_states.py``). A change meant to preserve
results must leave them all equal; a change meant to alter them rewrites the
file in the same commit, saying why.
"""

import json

import bitwise_states
import pytest

OLD_RECORD = bitwise_states.DATA.with_name("bitwise_states_3abce10.json")
OLD_SCENES = bitwise_states.DATA.with_name("scenes_3abce10")


def test_states_bitwise_as_recorded(tmp_path):
    record = json.loads(bitwise_states.DATA.read_text())
    if record["machine"] != bitwise_states.machine():
        pytest.skip(f"hashes recorded on {record['machine']}, this is "
                    f"{bitwise_states.machine()}: floats may round differently")
    assert record["steps"] == bitwise_states.STEPS
    now = bitwise_states.compute(tmp_path)
    assert sorted(now) == sorted(record["cases"]), "the cases changed: rewrite the record"
    differ = {case: [k for k in now[case] if now[case][k] != record["cases"][case].get(k)]
              for case in now}
    differ = {case: keys for case, keys in differ.items() if keys}
    assert not differ, f"states differ from commit {record['commit']}: {differ}"


def test_scene_files_written_at_3abce10_still_end_bitwise_as_then(tmp_path):
    """Nothing lost: the resolved scene.toml of every case as telesph wrote it at 3abce10
    (``tests/data/scenes_3abce10``, before the defaults changed and before
    material.artificial_viscosity existed) still runs to the states recorded then, or, for
    the cases the record's ``rerecorded`` block names (a change meant to alter their round-off,
    its commit and reason there), to the states recorded at that commit."""
    record = json.loads(OLD_RECORD.read_text())
    again = record.get("rerecorded", {})
    record["cases"].update(again.get("cases", {}))
    if record["machine"] != bitwise_states.machine():
        pytest.skip(f"hashes recorded on {record['machine']}, this is "
                    f"{bitwise_states.machine()}: floats may round differently")
    files = sorted(OLD_SCENES.glob("*.toml"))
    labels = {f: f.read_text().splitlines()[0].removeprefix("# ").split(":")[0] for f in files}
    assert sorted(labels.values()) == sorted(record["cases"])
    differ = {}
    for f, label in labels.items():
        now = bitwise_states.run_case(str(f), ())
        keys = [k for k in now if now[k] != record["cases"][label].get(k)]
        if keys:
            differ[label] = keys
    assert not differ, f"states differ from commit {record['commit']}: {differ}"


def test_a_checkpoint_written_at_3abce10_is_accepted_by_its_scene():
    """A state whose scene text is a 3abce10 file (no artificial_viscosity key) matches the
    scene that file loads to now, so an old run resumes."""
    import numpy as np

    from telesph import Simulation, scenefile

    path = OLD_SCENES / "hydrostatic_2d.toml"
    sim = Simulation(scenefile.load(str(path)))
    state = sim.get_state()
    state["scene"] = np.frombuffer(path.read_text().encode(), dtype=np.uint8)
    Simulation(scenefile.load(str(path))).set_state(state)  # no SceneError
    other = Simulation(scenefile.load(str(path), ["material.artificial_viscosity=0.5"]))
    with pytest.raises(Exception, match="artificial_viscosity"):
        other.set_state(state)
