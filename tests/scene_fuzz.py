"""A fuzzer of scene files: mutate every key of the built-in scenes, run each mutant two steps.

Each mutant is a built-in scene's resolved TOML (every key present) with one
mutation: a wrong type, NaN, +-inf, a negative, zero, huge or tiny number, a
vector of the wrong length, a deleted key, an extra key or table, an emptied
or duplicated array of tables. Every mutant goes through the command line
(``telesph run MUTANT.toml --steps 2``, in this process) and must end in one
of: refused (exit 2, one line naming the file), ran (exit 0) or stopped as
diverged (exit 3). Anything else (a traceback, another exit status, a run
past the time limit) is a failure, and so is a mutant that put a non-finite
number into the scene and was accepted (its resolved scene.toml is read back).

    python tests/scene_fuzz.py OUT.json [--count N] [--seed S]

Run it in a process of its own (``tests/test_reliability.py`` does, under a
memory cap): a mutant asking for too much memory must be refused, not tried.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TIME_LIMIT_S = 120  # per mutant: a run of two steps that takes longer counts as a hang


def leaf_paths(node, prefix=()) -> list[tuple]:
    """Every key path of a nested dict/list (tables, arrays of tables, vectors' items)."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append((*prefix, k))
            out += leaf_paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append((*prefix, i))
            out += leaf_paths(v, (*prefix, i))
    return out


def _get(node, path):
    for p in path:
        node = node[p]
    return node


def _number_mutations(v) -> list:
    big = [1e30, 1e300, -1e30, 1e-300, -1.0, 0.0, math.nan, math.inf, -math.inf]
    if isinstance(v, int | float) and not isinstance(v, bool) and v != 0:
        big += [-abs(v), v * 1e6, v * 1e-6, float(v) if isinstance(v, int) else int(v)]
    return big


def mutate(raw: dict, rng: np.random.Generator) -> tuple[str, dict]:
    """One mutant of a resolved scene dict: (description, mutant)."""
    paths = leaf_paths(raw)
    path = paths[rng.integers(len(paths))]
    out = copy.deepcopy(raw)
    parent = _get(out, path[:-1])
    key = path[-1]
    value = parent[key]
    kinds = ["type", "type", "delete", "extra"]
    if isinstance(value, int | float) and not isinstance(value, bool):
        kinds += ["number"] * 6
    if isinstance(value, list):
        kinds += ["shorter", "longer"]
        if value and isinstance(value[0], dict):
            kinds += ["empty", "duplicate"]
    kind = kinds[rng.integers(len(kinds))]
    name = ".".join(str(p) for p in path)
    if kind == "number":
        choices = _number_mutations(value)
        new = choices[rng.integers(len(choices))]
        parent[key] = new
        return f"{name}: {value!r} -> {new!r}", out
    if kind == "type":
        choices = ["text", True, [1.0, "x"], {"a": 1}, 3, 2.5]
        new = choices[rng.integers(len(choices))]
        parent[key] = new
        return f"{name}: {value!r} -> {new!r} (type)", out
    if kind == "delete":
        del parent[key]
        return f"{name}: deleted", out
    if kind == "extra" and isinstance(parent, dict) and rng.integers(2):
        parent[f"zz_unknown_{rng.integers(100)}"] = 1.0
        return f"{name}: extra key beside it", out
    if kind == "extra":
        out[f"zz_table_{rng.integers(100)}"] = {"x": 1}
        return "extra top-level table", out
    if kind == "shorter":
        parent[key] = value[:-1]
        return f"{name}: one item fewer", out
    if kind == "longer":
        parent[key] = value + [copy.deepcopy(value[-1]) if value else 1.0]
        return f"{name}: one item more", out
    if kind == "empty":
        parent[key] = []
        return f"{name}: emptied", out
    parent[key] = value + [copy.deepcopy(value[0])]
    return f"{name}: first entry duplicated", out


def has_non_finite(node) -> bool:
    """Whether a nested dict/list holds a NaN or an infinity."""
    if isinstance(node, dict):
        return any(has_non_finite(v) for v in node.values())
    if isinstance(node, list):
        return any(has_non_finite(v) for v in node)
    return isinstance(node, float) and not math.isfinite(node)


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang


def run_mutant(path: Path, out: Path) -> dict:
    """Run one mutant through the command line in this process; returns its outcome."""
    from telesph import cli

    err, std = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(TIME_LIMIT_S)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            code = cli.main(["run", str(path), "--out", str(out), "--steps", "2", "--quiet"])
        kind = {0: "ran", 2: "refused", 3: "diverged"}.get(code, f"exit {code}")
    except _Hang:
        kind = "hang"
    except BaseException as e:  # noqa: BLE001 - every escape is a finding
        import traceback

        kind = "traceback"
        err.write(f"{type(e).__name__}: {e}\n" + traceback.format_exc()[-1500:])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    message = [line for line in err.getvalue().splitlines()
               if line.startswith("telesph:")]
    rec = {"outcome": kind, "seconds": round(time.perf_counter() - t0, 3),
           "stderr": err.getvalue()[-2000:]}
    if kind == "refused":
        ok = len(message) == 1 and str(path) in message[0]
        rec["message"] = message[0] if message else ""
        if not ok:
            rec["outcome"] = "refused without a one-line message naming the file"
    return rec


def fuzz(count: int, seed: int, work: Path) -> list[dict]:
    """``count`` mutants spread over the built-in scenes, each run; their records."""
    import tomli_w

    from telesph import scenefile

    names = scenefile.builtin_names()
    bases = {n: scenefile.to_dict(scenefile.load(n)) for n in names}
    rng = np.random.default_rng(seed)
    records = []
    for k in range(count):
        name = names[k % len(names)]
        what, mutant = mutate(bases[name], rng)
        path = work / f"m{k:03d}_{name}.toml"
        try:
            path.write_text(tomli_w.dumps(mutant))
        except (TypeError, ValueError) as e:  # not expressible in TOML (e.g. a mixed array)
            records.append({"mutant": k, "scene": name, "mutation": what,
                            "outcome": "not TOML", "detail": str(e)})
            continue
        out = work / f"o{k:03d}"
        rec = {"mutant": k, "scene": name, "mutation": what, **run_mutant(path, out)}
        rec["non_finite_in"] = has_non_finite(mutant)
        if rec["outcome"] in ("ran", "diverged") and rec["non_finite_in"]:
            saved = out / "scene.toml"
            resolved = scenefile.to_dict(scenefile.load(str(saved))) if saved.exists() else {}
            rec["outcome"] = "accepted a non-finite value"
            rec["resolved_non_finite"] = has_non_finite(resolved)
        records.append(rec)
        print(f"{rec['outcome']:>9}  {name}: {what}", flush=True)
    return records


BAD = ("traceback", "hang", "accepted a non-finite value")


def main(argv: list[str]) -> int:
    import warnings

    warnings.simplefilter("ignore")
    out_json = Path(argv[0])
    count = int(argv[argv.index("--count") + 1]) if "--count" in argv else 200
    seed = int(argv[argv.index("--seed") + 1]) if "--seed" in argv else 0
    with tempfile.TemporaryDirectory() as tmp:
        records = fuzz(count, seed, Path(tmp))
    tally: dict[str, int] = {}
    for r in records:
        tally[r["outcome"]] = tally.get(r["outcome"], 0) + 1
    bad = [r for r in records if r["outcome"] not in ("ran", "refused", "diverged", "not TOML")]
    out_json.write_text(json.dumps({"count": count, "seed": seed, "tally": tally,
                                    "failures": bad, "mutants": records}, indent=1))
    print(f"{count} mutants: " + ", ".join(f"{v} {k}" for k, v in sorted(tally.items())))
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
