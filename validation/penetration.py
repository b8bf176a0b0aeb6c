"""Case 3: fluid leaking through a stretched membrane, with and without L^dens.

The paper's Fig. 2 scene (``membrane_2d``: 2D, fluid spacing l = 1 m, 600
fluid particles poured on a pinned-rim sheet, gravity ramped to 6 m/s^2
over 20 s, run to 40 s), as shipped (the body default: L^dens
``rest_volume_hybrid`` without body-body pressure, rest-volume summation) and with
``body[0].ldens = "off"`` (the conventional mass-spring model), which
differs from it in that key alone. Which body model ships was chosen by
the body-model study (``python -m validation.body_models``,
docs/body_models.md), which runs these settings for every candidate model
and its own L^dens-off baseline; this case checks the shipped one.

Settings (layers, body spacing l_b in m, spring coefficient k in N/m;
d = 3000 N s/m, h_spr = 2.1 l_b throughout): a stretch sweep at the paper's
3 layers and l_b = 0.5 (diameter ratio l_b / l = 0.5, design stretch
l / l_b = 2) with k = 1e6, 5e5, 3e5, 2e5 (the shipped scene) and 1e5;
1 layer at k = 1.2e6 and 2 layers at k = 6e5 (stiffer than 3 layers, so
that they stretch about as far, under the design stretch); l_b = 1/3
(design stretch 3) and l_b = 0.75 (design stretch 1.33) at 3 layers and
k = 4e5. One deviation from the shipped scene: the domain floor is moved
from y = 0 to y = -80 m, so that the sagging membrane (each run's lowest
particle is in its results, ``lowest_body_y``; the shipped floor would
stop the softest) never lands on the floor, where fluid could not get
below it (a run that does is undecidable, see below).

Leak test (``telesph.metrics.leak_census``), every 0.5 s of simulated
time: a fluid particle has leaked when it lies more than MARGIN = 0.5 l
below the membrane's bottom layer, the mesh through its particles in
their lattice order (a vertical ray up from it crosses that polyline an
odd number of times: fluid beside the bag outside it counts, fluid inside
the bag or beyond the membrane's ends does not, however far the springs
stretch and wherever other layers go). One below it within RIM_RADIUS of
the pinned rim when first seen there has slipped past the rim and is
counted apart (``past_rim``). A sample where the bottom layer is within
CONTACT of the floor (``floor_contact``) cannot show a leak, so a run
that touched the floor up to its design stretch is ``undecidable``, never
held. The counts with margins 0 and 2 l are kept too (``leaked_m0``,
``leaked_m2``). Until the mesh counter, the test was the lowest body
particle (any layer) per 1 m column, blind beside steep bag walls, under
stray particles and across empty columns of a stretched gap
(tests/test_metrics.py).

Stretch: the arc length of the bottom layer (the polyline through its
particles in their initial order, pinned ends included) over its rest
length, i.e. the membrane's mean stretch. The largest in-layer
nearest-neighbour spring ratio r / r0 (any layer) is kept as the local
stretch (``local_stretch``); it runs 1.4-2.3x the mean one. The peak
stretch of a run is the largest mean stretch sampled. The membrane
bounces (d does not damp it fully): the peaks come at t = 8-39 s, mostly
on the first rebound after the ramp (18-27 s), not at the end.

Per run: the leaked count over time, the largest leaked count and
fraction, the first leak (first sample with a leaked particle) and the
first breach (more than 0.1 % leaked), each as the running maximum of the
stretch at that sample, and the change of the count over the last 10 s.

Targets, for the shipped model (``default``):

1. in every setting, at most 0.1 % of the fluid leaked in the samples
   taken while the running maximum of the stretch is at most the design
   stretch l / l_b (a run that diverged before that counts as 100 %, one
   that touched the floor is undecidable and misses);
2. in every setting where ``off`` leaks more than 1 % of the fluid, the
   shipped model's largest leaked count at most 0.1 x that of ``off``,
   whatever stretch it reached (``series["targets"]`` flags the settings
   where it went beyond the design stretch: there docs/method.md section 8
   expects L^dens only to delay the breach).

Until the body-model study the case ran three L^dens variants and checked
the better of two after the fact, against an ``off`` baseline that also
differed in the density summation and body-body pressure; the numbers of
every model now come from that study's results file.

Runs that diverge (a particle passes the sound speed) are kept up to the
last good sample and flagged. ``--quick``: 1 layer at k = 2e6 only, ``off``
and ``default``, ramp 8 s, to 16 s; it checks both targets and that
``default`` leaks no more than ``off``.

Each run (:func:`runs`; its scene :func:`scene`) goes through
``telesph.runner.Run`` into ``DIR/runs/penetration/NAME`` and is measured from
that run directory alone (:func:`measure_run`): a sample is a frame, written
every SAMPLE = 0.5 s of simulated time (phase and id; the first step at or past
each multiple of 0.5 s, where until then a sample came 0.5 s after the last
one); the bottom layer and the in-layer springs come from the first frame (the
body as built) and the body spacing from scene.toml; a run that diverged
(run.json status) keeps its frames up to the divergence.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from telesph import scenefile
from telesph.metrics import SheetLeakCounter
from telesph.provenance import relative_to_repo

from .common import at_most
from .runs import Frame, by_id, execute, frames, params_of, run_info, scene_of, set_items

NAME = "penetration"
SCENE = "membrane_2d"
L_FLUID = 1.0  # fluid spacing l of the scene, m
MARGIN = 0.5 * L_FLUID  # leak margin below the membrane's bottom layer, m
CONTACT = L_FLUID  # the bottom layer this close to the floor: no fluid fits below it, m
RIM_RADIUS = L_FLUID  # below the membrane this close to its pinned rim: past the rim, m
FLOOR = -80.0  # domain floor, m (the scene's is 0)
SAMPLE = 0.5  # sampling interval, s
LEAK_LIMIT = 0.001  # target 1: largest leaked fraction up to the design stretch
RATIO_LIMIT = 0.1  # target 2: shipped model / off leaked counts
OFF_LEAKS = 0.01  # target 2 applies where off leaks more than this fraction
# name -> (--set overrides of the shipped scene, what it is)
VARIANTS = {"default": ({}, "as shipped: the body default (rest_volume_hybrid L^dens)"),
            "off": ({"body[0].ldens": "off"}, "L^dens off (conventional), nothing else")}
CANDIDATE = "default"

# group, layers, body spacing l_b (m), spring coefficient k (N/m)
SETTINGS = [("stretch", 3, 0.5, 1e6), ("stretch", 3, 0.5, 5e5), ("stretch", 3, 0.5, 3e5),
            ("stretch", 3, 0.5, 2e5), ("stretch", 3, 0.5, 1e5),
            ("layers", 1, 0.5, 1.2e6), ("layers", 2, 0.5, 6e5),
            ("ratio", 3, 1.0 / 3.0, 4e5), ("ratio", 3, 0.75, 4e5)]
QUICK_SETTINGS = [("layers", 1, 0.5, 2e6)]
PAPER_K = 2e5  # the shipped scene's k, N/m


def label(s: dict) -> str:
    """Short unique name of a setting."""
    return f"{s['layers']}L lb={s['spacing']:.3g} k={s['k']:.2g}"


def scene(quick: bool, layers: int | None = None, spacing: float | None = None,
          k: float | None = None, variant: str = CANDIDATE, group: str | None = None,
          sets=None):
    """The membrane scene of one setting (``layers``, body spacing ``spacing`` m, spring
    coefficient ``k`` N/m; by default the mode's first setting) and variant (a key of
    :data:`VARIANTS`), as ``--set`` overrides of the shipped scene, with a frame (phase,
    id) every :data:`SAMPLE` s. ``group`` only labels the setting. ``sets``: more scene
    keys (``{"solver.cfl": 0.3}``), as ``--set`` gives them.
    """
    first = dict(zip(("group", "layers", "spacing", "k"),
                     (QUICK_SETTINGS if quick else SETTINGS)[0], strict=True))
    layers, spacing, k = (first["layers"] if layers is None else layers,
                          first["spacing"] if spacing is None else spacing,
                          first["k"] if k is None else k)
    ramp, t_end = (8.0, 16.0) if quick else (20.0, 40.0)
    keys = ["solver.threads=1", f"domain.lo=[0.0, {FLOOR}]", f"gravity_ramp={ramp}",
            f"solver.t_end={t_end}", f"body[0].k={k!r}", f"body[0].layers={layers}",
            f"body[0].spacing={spacing!r}", f"output.frame_interval={SAMPLE}",
            'output.fields=["phase", "id"]']
    return scenefile.load(SCENE, keys + set_items(VARIANTS[variant][0]) + set_items(sets))


def geometry(first: Frame, spacing: float, floor: float) -> dict:
    """Bottom-layer ids in x order, its rest arc length (m), the in-layer springs (nearest
    neighbours at the body spacing ``spacing`` m in one layer) and a leak counter per
    margin (MARGIN, 0, 2 l; the floor at ``floor`` m), as built: the first frame of a run."""
    from scipy.spatial import cKDTree

    order = by_id(first)
    pid, phase = first.fields["id"][order], first.phase[order]
    x0 = first.points[order][:, :2].astype(float)
    body = phase > 0
    xb, pb = x0[body], pid[body]
    bottom = body & np.isclose(x0[:, 1], xb[:, 1].min())
    along = np.argsort(x0[bottom, 0])
    rest_arc = float(np.linalg.norm(np.diff(x0[bottom][along], axis=0), axis=1).sum())
    pairs = cKDTree(xb).query_pairs(spacing * (1.0 + 2e-6) + 1e-8, output_type="ndarray")
    r0 = np.linalg.norm(xb[pairs[:, 0]] - xb[pairs[:, 1]], axis=1)
    inlayer = (np.isclose(r0, spacing, rtol=1e-6)
               & np.isclose(xb[pairs[:, 0], 1], xb[pairs[:, 1], 1]))
    counters = {key: SheetLeakCounter(pid, phase, x0, 1, spacing, floor, m, CONTACT,
                                      RIM_RADIUS)
                for key, m in (("leaked", MARGIN), ("leaked_m0", 0.0),
                               ("leaked_m2", 2.0 * L_FLUID))}
    return {"bottom": pid[bottom][along], "rest_arc": rest_arc, "a": pb[pairs[inlayer, 0]],
            "b": pb[pairs[inlayer, 1]], "r0": r0[inlayer], "counters": counters}


def sample(frame: Frame, geo: dict) -> dict:
    """One frame (in order): fluid below the membrane's bottom layer through it (margins
    MARGIN, 0, 2 l) and past its rim (margin MARGIN), whether it touches the floor, mean
    and local stretch and the lowest body y (m)."""
    pid, phase = frame.fields["id"], frame.phase
    row = np.full(int(pid.max()) + 1, -1)
    row[pid] = np.arange(len(pid))
    x = frame.points[:, :2].astype(float)
    out = {}
    for key, counter in geo["counters"].items():
        leaked, rim, contact = counter.count(pid, phase, x)
        out[key] = len(leaked)
        if key == "leaked":
            out["past_rim"], out["floor_contact"] = len(rim), contact
    bottom = x[row[geo["bottom"]]]
    out["stretch"] = float(np.linalg.norm(np.diff(bottom, axis=0), axis=1).sum()) / geo[
        "rest_arc"]
    r = np.linalg.norm(x[row[geo["a"]]] - x[row[geo["b"]]], axis=1)
    out["local_stretch"] = float(np.max(r / geo["r0"]))
    out["body_ymin"] = float(x[phase > 0, 1].min())
    return out


def measure_run(run_dir: Path) -> dict:
    """One run's series (a sample per frame, every SAMPLE s) and summary (SI units), from
    its run directory; a run that diverged ends at its last frame before that.

    A fluid particle below the membrane counts as past the rim (``past_rim``) when it was
    within RIM_RADIUS of the pinned rim in the first sample it was below, as leaked
    (``leaked``) otherwise; ``floor_contact``: the bottom layer within CONTACT of the
    floor in that sample (nothing could get below it there).
    """
    run_dir = Path(run_dir)
    info, rec, sc = run_info(run_dir), params_of(run_dir), scene_of(run_dir)
    s = {k: rec["params"][k] for k in ("group", "layers", "spacing", "k")}
    cols = {k: [] for k in ("t", "leaked", "leaked_m0", "leaked_m2", "past_rim",
                            "floor_contact", "stretch", "local_stretch", "body_ymin")}
    geo, n_fluid = None, 0
    for frame in frames(run_dir):
        if geo is None:
            geo = geometry(frame, sc.body[0].spacing, float(sc.domain.lo[-1]))
            n_fluid = int(np.count_nonzero(frame.phase == 0))
        got = sample(frame, geo)
        cols["t"].append(frame.t)
        for key in cols:
            if key != "t":
                cols[key].append(got[key])
    diverged = None
    if info["status"] == "diverged":
        diverged = {"t": info["t"], "message": str(info["error"]).splitlines()[0]}
    out = {**s, "variant": rec["params"]["variant"], "n_fluid": n_fluid,
           "wall_s": info["wall_s"], "steps": info["steps"], "diverged": diverged,
           "design": L_FLUID / s["spacing"], "run_dir": relative_to_repo(run_dir),
           **{k: np.asarray(v) for k, v in cols.items()}}
    out.update(summarise(out))
    return out


def summarise(r: dict) -> dict:
    """Peak stretch, largest leak, first breaches, leak up to the design stretch."""
    t, leaked, stretch = r["t"], r["leaked"], r["stretch"]
    reached = np.maximum.accumulate(stretch)  # the largest stretch so far at each sample
    frac = leaked / r["n_fluid"]

    def first(mask):
        i = np.flatnonzero(mask)
        return (float(t[i[0]]), float(reached[i[0]])) if len(i) else (None, None)

    t_leak, s_leak = first(leaked > 0)
    t_breach, s_breach = first(frac > LEAK_LIMIT)
    within = reached <= r["design"]
    never_beyond = bool(within.all())
    contact = np.asarray(r["floor_contact"], bool)
    if r["diverged"] is not None and never_beyond:
        design_frac = 1.0  # lost before the design stretch: counts as a miss
    elif contact[within].any():
        design_frac = math.nan  # on the floor: nothing could get below, undecidable
    else:
        design_frac = float(frac[within].max()) if within.any() else 0.0
    late = t >= t[-1] - 10.0 - 1e-9
    t_floor = float(t[np.argmax(contact)]) if contact.any() else None
    return {"peak_stretch": float(stretch.max()), "peak_t": float(t[np.argmax(stretch)]),
            "peak_local": float(r["local_stretch"].max()),
            "lowest_body_y": float(r["body_ymin"].min()),
            "max_leaked": int(leaked.max()), "max_frac": float(frac.max()),
            "final_leaked": int(leaked[-1]), "final_frac": float(frac[-1]),
            "change_last_10s": int(leaked[late].max() - leaked[late].min()),
            "margin_spread": int(np.max(np.abs(np.stack([r["leaked_m0"], r["leaked_m2"]])
                                               - leaked))),
            "first_leak_t": t_leak, "first_leak_stretch": s_leak,
            "breach_t": t_breach, "breach_stretch": s_breach,
            "design_frac": design_frac, "within_design": never_beyond,
            "max_past_rim": int(np.max(r["past_rim"])), "floor_contact_t": t_floor,
            "verdict": verdict(design_frac, t_floor)}


def verdict(design_frac: float, t_floor: float | None) -> str:
    """held / leaked (more than LEAK_LIMIT up to the design stretch) / undecidable (the
    membrane touched the floor, where no fluid can get below it)."""
    if not np.isfinite(design_frac):
        return f"undecidable (on the floor from t = {t_floor:g} s)"
    return "held" if design_frac <= LEAK_LIMIT else "leaked"


def targets(runs: dict, settings: list[dict], variant: str) -> list[dict]:
    """Target 1 and 2 values of ``variant`` per setting (dicts; ``None`` where not checked)."""
    rows = []
    for s in settings:
        key = label(s)
        off, cand = runs[(key, "off")], runs[(key, variant)]
        ratio = cand["max_leaked"] / off["max_leaked"] if off["max_leaked"] else None
        applies = off["max_frac"] > OFF_LEAKS
        rows.append({"setting": key, "t1": cand["design_frac"],
                     "t2": ratio if applies else None,
                     "beyond_design": not cand["within_design"],
                     "diverged": cand["diverged"] is not None})
    return rows


def misses(rows: list[dict]) -> int:
    """How many target values miss their limits."""
    return sum(int(not r["t1"] <= LEAK_LIMIT)  # NaN (undecidable) misses
               + int(r["t2"] is not None and r["t2"] > RATIO_LIMIT) for r in rows)


def settings_of(quick: bool) -> list[dict]:
    """The settings (group, layers, spacing, k) of the mode."""
    return [dict(zip(("group", "layers", "spacing", "k"), s, strict=True))
            for s in (QUICK_SETTINGS if quick else SETTINGS)]


def variant_names(quick: bool) -> tuple[str, ...]:
    """The variants of the mode."""
    return tuple(VARIANTS)


def dir_name(s: dict, variant: str) -> str:
    """The run directory name of a setting and variant."""
    return f"{s['layers']}L_lb{s['spacing']:.3g}_k{s['k']:.2g}_{variant}"


def runs(quick: bool) -> list[tuple[str, dict]]:
    """(run directory name, ``scene()`` keywords) of every run: each setting, each
    variant."""
    return [(dir_name(s, v), {**s, "variant": v}) for s in settings_of(quick)
            for v in variant_names(quick)]


def run(out, quick: bool) -> tuple[list, dict]:
    """Every run of :func:`runs` through a run directory under ``out/runs/penetration``
    (a run that diverges is kept, up to its last frame), then :func:`measure`."""
    root = Path(out) / "runs" / NAME
    for name, params in runs(quick):
        execute(scene(quick, **params), root / name, case=NAME, params=params, require=False)
    return measure(root, quick)


def measure(run_dir: Path, quick: bool) -> tuple[list, dict]:
    """Every setting and variant from the case's folder of run directories (one per entry
    of :func:`runs`); checks on the shipped model against L^dens off."""
    ramp, t_end = (8.0, 16.0) if quick else (20.0, 40.0)
    names = variant_names(quick)
    settings = settings_of(quick)
    runs = {}
    for s in settings:
        for v in names:
            runs[(label(s), v)] = measure_run(Path(run_dir) / dir_name(s, v))
    table = {CANDIDATE: targets(runs, settings, CANDIDATE)}
    checks = []
    leak_def = (f"leak: fluid > {MARGIN:g} m below the membrane's bottom layer (mesh "
                "counter, past-rim apart); stretch: bottom-layer arc length / rest length")
    for s, row in zip(settings, table[CANDIDATE], strict=True):
        key = label(s)
        r, off = runs[(key, CANDIDATE)], runs[(key, "off")]
        params = {**s, "variant": CANDIDATE, "design_stretch": r["design"],
                  "peak_stretch": r["peak_stretch"], "n_fluid": r["n_fluid"],
                  "off_max_frac": off["max_frac"], "past_rim": r["max_past_rim"],
                  "verdict": r["verdict"], "wall_s": r["wall_s"]}
        note = f"{leak_def}; up to stretch {r['design']:.3g}"
        if r["diverged"] is not None:
            note += f"; diverged at t = {r['diverged']['t']:.2f} s"
        checks.append(at_most(NAME, f"{key}: leaked frac to design stretch", row["t1"],
                              LEAK_LIMIT, note=note, params=params))
        if row["t2"] is not None:
            note = (f"{leak_def}; off leaks {off['max_leaked']} of {off['n_fluid']}, "
                    f"{CANDIDATE} {r['max_leaked']}")
            if row["beyond_design"]:
                note += (f"; stretched to {r['peak_stretch']:.3g}, beyond the design "
                         f"stretch {r['design']:.3g}")
            checks.append(at_most(NAME, f"{key}: leaked / off leaked count", row["t2"],
                                  RATIO_LIMIT, note=note, params=params))
    if quick:
        s = settings[0]
        mine, off = runs[(label(s), CANDIDATE)], runs[(label(s), "off")]
        checks.append(at_most(NAME, f"{label(s)}: {CANDIDATE} - off largest leaked count",
                              mine["max_leaked"] - off["max_leaked"], 0.0, note=leak_def,
                              params={**s, "off": off["max_leaked"],
                                      CANDIDATE: mine["max_leaked"]}))
    series = {"runs": list(runs.values()), "checked": CANDIDATE, "targets": table,
              "settings": settings, "margin_m": MARGIN, "floor_m": FLOOR, "ramp_s": ramp,
              "t_end_s": t_end, "quick": quick, "paper_k": PAPER_K,
              "particles": sum(r["n_fluid"] for r in runs.values()),
              "wall_s": {f"{k[0]} {k[1]}": r["wall_s"] for k, r in runs.items()}}
    return checks, series


STYLE = {"off": ("C3", "o", "L^dens off (conventional)"),
         "default": ("C1", "D", "as shipped (rest_volume_hybrid L^dens)")}


def plot(series: dict, path) -> None:
    """(a) leaks against time, (b) leaks against peak stretch, (c) per setting, (d) breaches."""
    import matplotlib.pyplot as plt

    runs = series["runs"]
    variants = [v for v in VARIANTS if any(r["variant"] == v for r in runs)]
    stretch_runs = [r for r in runs if r["group"] == "stretch"]
    base = [r for r in stretch_runs if np.isclose(r["k"], series["paper_k"])] or \
        [r for r in runs if label(r) == label(series["settings"][0])]
    fig, axes = plt.subplots(2, 2, figsize=(13, 9.5))
    ax = axes[0, 0]
    twin = ax.twinx()
    for r in base:
        c, m, name = STYLE[r["variant"]]
        ax.plot(r["t"], 100 * np.asarray(r["leaked"]) / r["n_fluid"], color=c, lw=1.5,
                label=name)
        twin.plot(r["t"], r["stretch"], color=c, lw=0.8, ls=":")
    twin.axhline(base[0]["design"], color="k", lw=0.6, ls="--")
    twin.set_ylim(0.95, 1.08 * max([base[0]["design"]] + [r["peak_stretch"] for r in base]))
    twin.set_ylabel("mean stretch (dotted; dashed: design stretch)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("leaked fluid (% of particles)")
    ax.set_title(f"(a) leaks over time, {label(base[0])} N/m")
    ax.legend(loc="upper left", fontsize=8)

    ax = axes[0, 1]
    if stretch_runs:
        for v in variants:
            rs = sorted((r for r in stretch_runs if r["variant"] == v),
                        key=lambda r: r["peak_stretch"])
            c, m, name = STYLE[v]
            ax.plot([r["peak_stretch"] for r in rs], [100 * r["max_frac"] for r in rs],
                    color=c, marker=m, label=name)
            for r in rs:
                if r["diverged"] is not None:
                    ax.plot(r["peak_stretch"], 100 * r["max_frac"], "kx", ms=9)
        ax.axvline(stretch_runs[0]["design"], color="k", ls="--", lw=0.8,
                   label="design stretch l / l_b")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_ylim(0, 200)
        ax.axhline(100 * LEAK_LIMIT, color="grey", lw=0.6, ls=":")
        ax.set_title("(b) 3 layers, l_b = 0.5 m: k sweep (x: diverged)")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no stretch sweep (--quick)", ha="center", transform=ax.transAxes)
    ax.set_xlabel("peak mean stretch (arc length / rest length)")
    ax.set_ylabel("largest leaked fraction (%)")

    keys = [label(s) for s in series["settings"] if s["group"] != "stretch"]
    keys += [label(s) for s in series["settings"] if s["group"] == "stretch"
             and np.isclose(s["k"], series["paper_k"])]
    by = {(label(r), r["variant"]): r for r in runs}
    width = 0.8 / len(variants)
    pos = np.arange(len(keys))
    designs = np.array([by[(k, variants[0])]["design"] for k in keys])
    for col, ax in enumerate(axes[1]):
        for j, v in enumerate(variants):
            c, m, name = STYLE[v]
            xs = pos + (j - (len(variants) - 1) / 2) * width
            rs = [by[(k, v)] for k in keys]
            div = np.array([r["diverged"] is not None for r in rs])
            if col == 0:
                ax.bar(xs, [100 * r["max_frac"] for r in rs], width, color=c, label=name)
                for xi, r, d in zip(xs, rs, div, strict=True):
                    ax.text(xi, 100 * r["max_frac"], "div." if d else str(r["max_leaked"]),
                            ha="center", va="bottom", fontsize=6)
                continue
            held = np.array([r["breach_stretch"] is None for r in rs])
            ys = np.array([r["peak_stretch"] if h else r["breach_stretch"]
                           for r, h in zip(rs, held, strict=True)])
            ok = held & ~div
            ax.scatter(xs[~held], ys[~held], color=c, marker=m, label=f"{name}: breached")
            ax.scatter(xs[ok], ys[ok], facecolors="none", edgecolors=c, marker=m,
                       label=f"{name}: held (at its peak)")
            if div.any():
                ax.scatter(xs[div], ys[div], color=c, marker="x", s=50,
                           label=f"{name}: diverged (at its peak)")
        ax.set_xticks(pos, [k.replace(" k=", "\nk=") + f"\ndesign {d:.3g}"
                            for k, d in zip(keys, designs, strict=True)], fontsize=7)
        if col == 0:
            ax.set_yscale("symlog", linthresh=0.1)
            ax.set_ylim(0, 200)
            ax.axhline(100 * LEAK_LIMIT, color="grey", lw=0.6, ls=":")
            ax.set_ylabel("largest leaked fraction (%; labels: particles)")
            ax.set_title("(c) largest leaked fraction per setting (k in N/m, l_b in m)")
            ax.legend(fontsize=7, loc="upper right")
        else:
            ax.hlines(designs, pos - 0.45, pos + 0.45, color="k", lw=1.5,
                      label="design stretch l / l_b")
            ax.set_ylabel("mean stretch (arc length / rest length)")
            ax.set_title("(d) stretch reached at the first breach (> 0.1 % leaked)")
            ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3)
    fig.suptitle(f"Penetration of a pinned membrane ({SCENE}, l = 1 m): leak = fluid > "
                 f"{series['margin_m']:g} m below the body's lowest particle per 1 m column",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
