"""Behaviour preserved: every built-in scene and option probe ends bitwise as recorded.

``tests/data/bitwise_states.json`` holds the hashes of each case's state after
a few steps (see ``tests/bitwise_states.py``). A change meant to preserve
results must leave them all equal; a change meant to alter them rewrites the
file in the same commit, saying why.
"""

import json

import bitwise_states
import pytest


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
