"""Fig. 2 (paper section 4.1): fluid on a rubber membrane, with and without L^dens.

A three-layer membrane with a pinned rim carries a block of fluid; gravity
is ramped up and the membrane stretches into a bag. The method (L^dens as
shipped, ``body[0].ldens`` = rest_volume_hybrid) and the conventional model
(``body[0].ldens = "off"``) are run from the same scene side by side.

Full: the 3D scene ``membrane_3d`` as shipped (``fig2.png``: a 3D view with
the front half of the membrane cut away, and the cross-section through the
centre plane y = 8 m) and the 2D scene ``membrane_2d`` as shipped
(``fig2_2d.png``, a companion: the 2D scene is itself a cross-section).
``--quick``: the 2D companion only (two runs of about 10 s each with one
thread; the two 3D runs take 2-3 minutes each).

Each figure: rows = method / conventional, columns = snapshot times; body
particles are drawn at their initial diameter (the body spacing), fluid
particles at theirs (the fluid spacing), coloured held (blue) or leaked
(red); below them the leaked count over time for both, and the membrane's
sag and stretch.

Leak (``telesph.metrics.SheetLeakCounter``, as in
``validation/penetration.py``): a fluid particle more than 0.5 m (half the
fluid spacing) below the membrane's bottom layer, the mesh through its
particles in lattice order (past the pinned rim included). Sag: the
initial height of the lowest body particle minus its current height.
Stretch: the bottom layer's nearest-neighbour distances (pairs one body
spacing apart at t = 0, pinned rim included), summed, over their rest sum
(in 2D this is the bottom layer's arc length over its rest length); the
largest single pair ratio is kept as the local stretch.

Written per figure: ``STEM.png``, ``STEM_leaks.csv`` (every plotted series),
``STEM_caption.txt``, ``STEM.json`` (provenance and the numbers), and the
two run directories ``STEM/method`` and ``STEM/conventional`` (open
``*.pvd`` in ParaView).
"""

from __future__ import annotations

import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from telesph import scenefile
from telesph.metrics import SheetLeakCounter
from telesph.provenance import relative_to_repo

from .common import (
    circles,
    diagnostics,
    frames,
    run_info,
    run_scene,
    save_small_png,
    story_check,
    story_lines,
    write_csv,
    write_provenance,
)

L_FLUID = 1.0  # fluid spacing l of both scenes, m: floor contact and rim radius
MARGIN = 0.5 * L_FLUID  # leak margin below the membrane's bottom layer, m
MODELS = {"method": (), "conventional": ('body[0].ldens="off"',)}
LABELS = {"method": "method (L$^{dens}$ as shipped)",
          "conventional": "conventional (no L$^{dens}$)"}
COLOURS = {"method": "C0", "conventional": "C3"}
HELD, LEAKED, BODY = "#3a7fc4", "#e0301e", "#555555"

# Parameters that differ from the paper (docs/method.md sections 2, 5, 7, 8 and the scene headers).
DEVIATIONS_COMMON = [
    "k_press: not the paper's 2.2 (m/s)^2 but c^2 with c = 10 sqrt(2 g H) (derived from the "
    "fluid height), so the fluid is weakly compressible (docs/method.md 2).",
    "Loading: the paper pours fluid in; here a block of fluid rests 0.25 l above the membrane "
    "at t = 0 and gravity is ramped from 0 to 6 m/s^2 over 20 s (quasi-static loading, a calm "
    "start; a full-gravity drop makes the membrane a trampoline, docs/method.md 8).",
    "h_spr = 2.1 body spacings (the paper's 2.1 l_avr read as the body's own spacing, "
    "docs/method.md 7.7).",
    "The body model and fluid keys are the defaults (docs/body_models.md, docs/defaults.md): "
    "L^dens rest_volume_hybrid (the rest volume follows 1/L^dens where the membrane is "
    "compressed, the threshold toward fluid alone falls where it is stretched), no body-body "
    "SPH pressure (the literal reading self-pressurises the stretched membrane, docs/method.md "
    "7.6), rest-volume summation, cubic spline at 2 l, Tait, artificial viscosity 0.5.",
]


@dataclass
class Setup:
    """One figure: the scene it runs, its overrides and how it is drawn."""

    stem: str
    scene: str
    dim: int
    sets: tuple[str, ...] = ()
    times: tuple[float, ...] = (0.0, 10.0, 20.0, 23.0, 40.0)
    section_y: float = 8.0  # 3D: centre of the cross-section slab, m
    section_half: float = 0.75  # 3D: half width of the slab, m
    deviations: list[str] = field(default_factory=list)
    title: str = ""


SETUP_3D = Setup(
    stem="fig2", scene="membrane_3d", dim=3, times=(0.0, 10.0, 20.0, 25.0, 40.0),
    title="Fig. 2, 3D (membrane_3d): fluid on a rubber membrane, with and without L$^{dens}$",
    deviations=[
        "k = 1.5e4 N/m, d = 300 N s/m instead of 30 N/m and 10 N s/m: in the paper's units "
        "(l_avr = 1 m, g = 6 m/s^2, rho = 1000 kg/m^3) the paper's springs cannot hold the water "
        "(the membrane tears); chosen by measurement so that the full load stretches the "
        "membrane into a bag, below the design stretch 2 of the 0.5 diameter ratio.",
        "Coarse: fluid spacing 1 m (800 fluid particles) on a 16 x 16 m membrane of body "
        "spacing 0.5 m (3 x 33 x 33 particles); the paper's sizes are not given.",
    ])
SETUP_2D = Setup(
    stem="fig2_2d", scene="membrane_2d", dim=2,
    title="Fig. 2, 2D companion (membrane_2d): fluid on a rubber membrane, "
          "with and without L$^{dens}$",
    deviations=[
        "2D (the paper's Fig. 2 is 3D): a 40 m membrane of body spacing 0.5 m, 3 layers, "
        "600 fluid particles of spacing 1 m.",
        "k = 2e5 N/m, d = 3000 N s/m instead of 30 N/m and 10 N s/m: in the paper's units "
        "(l_avr = 1 m, g = 6 m/s^2, rho = 1000 kg/m^3) the paper's springs cannot hold the water "
        "(the membrane tears); chosen (with the paper's kernels and mass summation, before the "
        "body-model study) so that the full load stretches the membrane about 1.8x, below the "
        "design stretch 2 of the 0.5 diameter ratio; d does not damp it fully (it keeps "
        "bouncing).",
    ])


def run_dirs(out: Path, setup: Setup) -> dict[str, Path]:
    """The run directory of each model: ``out/STEM/MODEL``."""
    return {m: Path(out) / setup.stem / m for m in MODELS}


def simulate(out: Path, setup: Setup, threads: int = 1) -> dict[str, dict]:
    """Run the method and the conventional model into their run directories; wall s each."""
    info = {}
    for model, sets in MODELS.items():
        t0 = time.perf_counter()
        run_scene(setup.scene, run_dirs(out, setup)[model], list(setup.sets) + list(sets),
                  threads=threads)
        info[model] = {"wall_s": time.perf_counter() - t0}
    return info


def bottom_pairs(f0) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Ids of bottom-layer nearest-neighbour pairs at t = 0, their rest lengths, the spacing."""
    body = f0.phase > 0
    x, ids = f0.points[body], f0.fields["id"][body]
    up = x[:, -1]
    bottom = np.isclose(up, up.min())
    xb, ib = x[bottom], ids[bottom]
    d, _ = cKDTree(xb).query(xb, k=2)
    spacing = float(np.median(d[:, 1]))
    pairs = np.array(sorted(cKDTree(xb).query_pairs(1.01 * spacing)))
    r0 = np.linalg.norm(xb[pairs[:, 0]] - xb[pairs[:, 1]], axis=1)
    return ib[pairs[:, 0]], ib[pairs[:, 1]], r0, spacing


def analyse(run_dir: Path, setup: Setup) -> dict:
    """Per-frame series (leaked count, lowest body height, sag, stretch) and snapshots."""
    d = setup.dim
    cols = {k: [] for k in ("t", "leaked", "lowest", "stretch", "local_stretch")}
    snaps = {}
    geo = None
    want = np.array(setup.times)
    floor = float(scenefile.load(str(Path(run_dir) / "scene.toml")).domain.lo[-1])
    for f in frames(run_dir):
        if geo is None:
            a, b, r0, spacing = bottom_pairs(f)
            geo = {"a": a, "b": b, "r0": r0, "body_spacing": spacing,
                   "lowest0": float(f.points[f.phase > 0, d - 1].min()),
                   "counter": SheetLeakCounter(f.fields["id"], f.phase, f.points[:, :d], 1,
                                               spacing, floor, MARGIN, L_FLUID, L_FLUID)}
        x = f.points[:, :d]
        phase = f.phase
        fluid, body = phase == 0, phase > 0
        ids = f.fields["id"]
        through, past_rim, _ = geo["counter"].count(ids, phase, x)
        leaked = np.isin(ids[fluid], np.concatenate([through, past_rim]))
        row = np.full(int(ids.max()) + 1, -1)
        row[ids] = np.arange(len(ids))
        r = np.linalg.norm(x[row[geo["a"]]] - x[row[geo["b"]]], axis=1)
        cols["t"].append(f.t)
        cols["leaked"].append(int(leaked.sum()))
        cols["lowest"].append(float(x[body, -1].min()))
        cols["stretch"].append(float(r.sum() / geo["r0"].sum()))
        cols["local_stretch"].append(float(np.max(r / geo["r0"])))
        # frames fall on the first step past each output time: take the nearest one
        near = np.abs(want - f.t) < 0.1
        if near.any():
            snaps[float(want[near][0])] = {"t": f.t, "x": x[fluid], "leaked": leaked,
                                           "xb": x[body]}
        n_fluid, n_body = int(fluid.sum()), int(body.sum())
    out = {k: np.asarray(v) for k, v in cols.items()}
    out["sag"] = geo["lowest0"] - out["lowest"]
    dg = diagnostics(run_dir)
    ri = run_info(run_dir)
    dt = dg["dt"][dg["dt"] > 0]  # the first row is t = 0, before any step
    out.update(snaps=snaps, n_fluid=n_fluid, n_body=n_body, body_spacing=geo["body_spacing"],
               dt=(float(dt.min()), float(dt.max())), steps=int(ri["steps"]),
               run_wall_s=float(ri["wall_s"]))
    return out


def summary(r: dict) -> dict:
    """The numbers a figure reports for one model."""
    return {"n_fluid": r["n_fluid"], "n_body": r["n_body"], "max_leaked": int(r["leaked"].max()),
            "final_leaked": int(r["leaked"][-1]),
            "max_leaked_frac": float(r["leaked"].max() / r["n_fluid"]),
            "first_leak_t": (float(r["t"][np.argmax(r["leaked"] > 0)])
                             if (r["leaked"] > 0).any() else None),
            "max_sag_m": float(r["sag"].max()), "final_sag_m": float(r["sag"][-1]),
            "peak_stretch": float(r["stretch"].max()),
            "peak_local_stretch": float(r["local_stretch"].max()),
            "dt_range_s": r["dt"], "steps": r["steps"], "run_wall_s": r["run_wall_s"]}


def story(models: dict[str, dict]) -> dict:
    """The Fig. 2 story as checks (value <= tolerance passes) on the two runs' summaries
    (:func:`summary`): the membrane stretches into a bag under the fluid in both runs, the
    method holds the fluid (at most 0.1 % leaked, the penetration case's target) and the
    conventional model leaks (more than 1 %, and more than 10 times the method)."""
    m, c = models["method"], models["conventional"]
    return {
        "the method holds: largest leaked fraction": story_check(m["max_leaked_frac"], 0.001),
        "the conventional model leaks: -largest leaked fraction": story_check(
            -c["max_leaked_frac"], -0.01),
        "10x fewer leaks: 10 x method's - conventional's largest leaked count": story_check(
            10 * m["max_leaked"] - c["max_leaked"], 0.0),
        "the method's membrane stretches: -peak mean stretch": story_check(
            -m["peak_stretch"], -1.2),
        "the conventional membrane stretches: -peak mean stretch": story_check(
            -c["peak_stretch"], -1.2),
    }


def scene_params(setup: Setup) -> dict:
    """The shipped scene's membrane and fluid parameters (for the caption)."""
    sc = scenefile.load(setup.scene, list(setup.sets))
    b = sc.body[0]
    return {"k": b.k, "d": b.d, "layers": b.layers, "body_spacing": b.spacing,
            "h_spr": b.h_spr, "specific_gravity": b.specific_gravity, "ldens": b.ldens,
            "gravity_ramp": sc.gravity_ramp, "t_end": sc.solver.t_end}


def caption(setup: Setup, params: dict, res: dict[str, dict]) -> str:
    """The caption: the set-up, the measured numbers, the story checks, the deviations."""
    sm, sc = summary(res["method"]), summary(res["conventional"])
    told = story_lines(story({"method": sm, "conventional": sc}))
    n = sm["n_fluid"]
    text = (
        f"{setup.title.replace('$^{dens}$', '^dens').replace('L$', 'L')}. Scene {setup.scene} "
        f"as shipped ({params['layers']} layers, body spacing {params['body_spacing']:g} m = "
        f"0.5 x fluid spacing, specific gravity {params['specific_gravity']:g}, "
        f"k = {params['k']:g} N/m, d = {params['d']:g} N s/m, h_spr = {params['h_spr']:g} body "
        f"spacings, rim pinned, gravity ramped over {params['gravity_ramp']:g} s, run to "
        f"{params['t_end']:g} s). Top rows: the method (body[0].ldens = \"{params['ldens']}\"); "
        "bottom rows: the conventional model (body[0].ldens = \"off\"), same scene otherwise. "
        "Body particles grey at their initial diameter, fluid particles at theirs, blue held, "
        f"red leaked (more than {MARGIN:g} m below the membrane's bottom layer, or past its rim; "
        "panel titles count the whole scene). "
        f"Leaked: method {sm['max_leaked']} of {n} at most, conventional {sc['max_leaked']} of "
        f"{n} at most ({sc['final_leaked']} at the end). Sag up to {sm['max_sag_m']:.1f} m "
        f"(method) and {sc['max_sag_m']:.1f} m (conventional); mean bottom-layer stretch up to "
        f"{sm['peak_stretch']:.2f}x and {sc['peak_stretch']:.2f}x (local, one spring: "
        f"{sm['peak_local_stretch']:.2f}x and {sc['peak_local_stretch']:.2f}x). Time step "
        f"{1e3 * min(sm['dt_range_s'][0], sc['dt_range_s'][0]):.2f}-"
        f"{1e3 * max(sm['dt_range_s'][1], sc['dt_range_s'][1]):.2f} ms (CFL estimates). "
        + told[0] + " " + "; ".join(line.strip() for line in told[1:]) + ". "
        "Differs from the paper: " + " ".join(
            f"({i}) {s}" for i, s in enumerate(setup.deviations + DEVIATIONS_COMMON, 1)))
    return text


def _circles(ax, xy: np.ndarray, diameter: float, colour, zorder: int, alpha: float = 1.0):
    if len(xy):
        circles(ax, xy, diameter, facecolors=colour, edgecolors="none", alpha=alpha,
                zorder=zorder)


def draw_section(ax, snap: dict, setup: Setup, body_d: float, lim: dict) -> None:
    """Cross-section: the 2D scene, or a slab of the 3D scene around y = section_y."""
    x, xb, leaked = snap["x"], snap["xb"], snap["leaked"]
    if setup.dim == 3:
        keep = np.abs(x[:, 1] - setup.section_y) < setup.section_half
        keep_b = np.abs(xb[:, 1] - setup.section_y) < setup.section_half
        x, leaked, xb = x[keep][:, [0, 2]], leaked[keep], xb[keep_b][:, [0, 2]]
    _circles(ax, xb, body_d, BODY, 2)
    _circles(ax, x[~leaked], L_FLUID, HELD, 3, 0.85)
    _circles(ax, x[leaked], L_FLUID, LEAKED, 4, 0.95)
    ax.set_xlim(*lim["x"])
    ax.set_ylim(*lim["up"])
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)


def draw_3d(ax, snap: dict, setup: Setup, lim: dict) -> None:
    """3D view, the front half of the membrane (y < section_y) cut away."""
    from matplotlib.ticker import MaxNLocator

    x, xb, leaked = snap["x"], snap["xb"], snap["leaked"]
    back = xb[:, 1] >= setup.section_y
    ax.scatter(*xb[back].T, s=1.2, c=BODY, alpha=0.55, depthshade=False, linewidths=0)
    ax.scatter(*x[~leaked].T, s=5, c=HELD, alpha=0.9, depthshade=True, linewidths=0)
    ax.scatter(*x[leaked].T, s=7, c=LEAKED, alpha=1.0, depthshade=False, linewidths=0)
    ax.set_xlim(*lim["x"])
    ax.set_ylim(*lim["x"])
    ax.set_zlim(*lim["up"])
    span = lim["up"][1] - lim["up"][0]
    ax.set_box_aspect((lim["x"][1], lim["x"][1], span), zoom=1.0)
    ax.view_init(elev=14, azim=-62)
    ax.tick_params(labelsize=6, pad=-2)
    for a in (ax.xaxis, ax.yaxis, ax.zaxis):
        a.set_major_locator(MaxNLocator(3))


def plot(path: Path, setup: Setup, res: dict[str, dict], text: str) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    times = [t for t in setup.times if all(t in res[m]["snaps"] for m in MODELS)]
    nt = len(times)
    three = setup.dim == 3
    rows = [(m, kind) for m in MODELS for kind in (("3d", "section") if three else ("section",))]
    body_d = res["method"]["body_spacing"]
    lim = ({"x": (0.0, 16.0), "up": (-0.5, 35.0)} if three else
           {"x": (0.0, 40.0), "up": (-0.5, 72.0)})
    # row heights in inches: snapshot rows, the time-series row, the caption
    left, right = 0.75, 0.8
    width = 2.5 * nt + left + right - 0.6
    lines = textwrap.wrap(text, width=int((width - left) / 0.057))  # about 0.057 in per char
    heights = [3.2 if k == "3d" else 3.0 if three else 3.4 for _, k in rows]
    heights += [2.4, 0.2 + len(lines) * 7 * 1.25 / 72]
    head = 0.45
    gap = 0.6  # inches between rows
    height = sum(heights) + head + gap * (len(heights) - 1)
    fig = plt.figure(figsize=(width, height))
    gs = fig.add_gridspec(len(rows) + 2, nt * 2, height_ratios=heights,
                          hspace=gap * len(heights) / sum(heights), wspace=0.4,
                          left=left / width, right=1 - right / width, top=1 - head / height,
                          bottom=0.05 / height)
    for i, (model, kind) in enumerate(rows):
        for j, t in enumerate(times):
            snap = res[model]["snaps"][t]
            if kind == "3d":
                ax = fig.add_subplot(gs[i, 2 * j:2 * j + 2], projection="3d")
                draw_3d(ax, snap, setup, lim)
            else:
                ax = fig.add_subplot(gs[i, 2 * j:2 * j + 2])
                draw_section(ax, snap, setup, body_d, lim)
            n_leak = int(snap["leaked"].sum())
            ax.set_title(f"t = {t:g} s: {n_leak} leaked", fontsize=8,
                         color=LEAKED if n_leak else "k", pad=2)
            if j == 0:
                what = ("3D view, front half of membrane cut away" if kind == "3d" else
                        (f"section {setup.section_y - setup.section_half:g} m < y < "
                         f"{setup.section_y + setup.section_half:g} m" if three else
                         "the 2D scene"))
                label = f"{LABELS[model]}\n{what}"
                if kind == "3d":
                    ax.text2D(-0.12, 0.5, label, transform=ax.transAxes, rotation=90,
                              va="center", ha="center", fontsize=8,
                              color=COLOURS[model])
                else:
                    ax.set_ylabel(label + ("\nz (m)" if three else "\ny (m)"), fontsize=8,
                                  color=COLOURS[model])
    base = len(rows)
    ax = fig.add_subplot(gs[base, : nt])
    for m in MODELS:
        r = res[m]
        ax.plot(r["t"], r["leaked"], color=COLOURS[m], lw=1.6, label=LABELS[m])
    n = res["method"]["n_fluid"]
    ax.set_xlabel("t (s)", fontsize=8)
    ax.set_ylabel(f"leaked fluid particles (of {n})", fontsize=8)
    ax.set_title("leaked-particle count over time", fontsize=9)
    ax.set_ylim(bottom=-0.03 * max(1, max(res[m]["leaked"].max() for m in MODELS)) - 0.5)
    ax.legend(fontsize=7, loc="upper left")
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    sec = ax.secondary_yaxis("right", functions=(lambda v: 100 * v / n, lambda p: p * n / 100))
    sec.set_ylabel("% of the fluid", fontsize=7)
    sec.tick_params(labelsize=7)
    ax = fig.add_subplot(gs[base, nt + (1 if nt % 2 else 0):])
    twin = ax.twinx()
    for m in MODELS:
        r = res[m]
        ax.plot(r["t"], r["sag"], color=COLOURS[m], lw=1.4)
        twin.plot(r["t"], r["stretch"], color=COLOURS[m], lw=0.9, ls=":")
    ax.set_xlabel("t (s)", fontsize=8)
    ax.set_ylabel("sag: drop of the lowest\nbody particle (m, solid)", fontsize=8)
    twin.set_ylabel("mean stretch of the\nbottom layer (dotted)", fontsize=8)
    design = L_FLUID / body_d  # fluid spacing / body spacing
    peak = max(res[m]["stretch"].max() for m in MODELS)
    near = design <= 1.25 * peak  # draw the design stretch when it is near the data
    top = 1.05 * max(design, peak) if near else max(1.5, 1.08 * peak)
    if near:
        twin.axhline(design, color="k", lw=0.6, ls="--")
        twin.text(0.01, design, f"design stretch {design:g} (l / l_b)", fontsize=6,
                  transform=twin.get_yaxis_transform(), ha="left", va="bottom")
    else:
        twin.text(0.01, 0.97, f"design stretch {design:g} (l / l_b): above the axis",
                  transform=twin.transAxes, ha="left", va="top", fontsize=6)
    twin.set_ylim(0.98, top)
    ax.set_title("membrane sag and stretch", fontsize=9)
    ax.tick_params(labelsize=7)
    twin.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    handles = [Line2D([], [], color=HELD, marker="o", ls="", label="fluid, held"),
               Line2D([], [], color=LEAKED, marker="o", ls="", label="fluid, leaked"),
               Line2D([], [], color=BODY, marker="o", ls="", label="body (membrane)")]
    fig.legend(handles=handles, loc="upper right", fontsize=8, ncol=3, frameon=False,
               bbox_to_anchor=(1.0, 1.0))
    fig.suptitle(setup.title, fontsize=11, x=0.01, y=1 - 0.12 / height, ha="left", va="top")
    tax = fig.add_subplot(gs[base + 1, :])
    tax.axis("off")
    tax.text(0.0, 1.0, "\n".join(lines), fontsize=7, va="top", ha="left",
             transform=tax.transAxes, linespacing=1.25)
    save_small_png(fig, path)
    plt.close(fig)


def make_one(out: Path, setup: Setup, threads: int = 1) -> list[Path]:
    """Run, analyse, plot and write one figure's files."""
    out = Path(out)
    walls = simulate(out, setup, threads)
    dirs = run_dirs(out, setup)
    res = {m: analyse(dirs[m], setup) for m in MODELS}
    t = res["method"]["t"]
    t_conv = res["conventional"]["t"]
    if len(t) != len(t_conv) or not np.allclose(t, t_conv, atol=0.05):
        raise RuntimeError(f"{setup.stem}: the two runs wrote frames at different times")
    params = scene_params(setup)
    text = caption(setup, params, res)
    png = out / f"{setup.stem}.png"
    plot(png, setup, res, text)
    csv = out / f"{setup.stem}_leaks.csv"
    cols = {"t": t, "t_conventional": t_conv}
    for key in ("leaked", "lowest", "sag", "stretch", "local_stretch"):
        for m in MODELS:
            cols[f"{key}_{m}"] = res[m][key]
    write_csv(csv, cols, header=(
        f"{setup.stem}: {setup.scene}, method (ldens as shipped) and conventional "
        f"(ldens = off); leaked: fluid particles more than {MARGIN:g} m below the lowest "
        "body particle in their 1 m column (of " f"{res['method']['n_fluid']}); lowest: "
        "lowest body particle height (m); sag: its drop from t = 0 (m); stretch: bottom "
        "layer's summed nearest-neighbour distances / rest sum; local_stretch: largest pair "
        "ratio"))
    cap = out / f"{setup.stem}_caption.txt"
    cap.write_text(text + "\n")
    prov = out / f"{setup.stem}.json"
    write_provenance(prov, {
        "figure": setup.stem, "scene": setup.scene, "overrides": list(setup.sets),
        "models": {m: {"overrides": list(setup.sets) + list(MODELS[m]),
                       "run_dir": relative_to_repo(dirs[m], out), **walls[m],
                       **summary(res[m])} for m in MODELS},
        "story": story({m: summary(res[m]) for m in MODELS}),
        "scene_params": params, "snapshot_times_s": list(setup.times), "leak_margin_m": MARGIN,
        "leak_bin_m": L_FLUID, "caption": text,
        "deviations_from_paper": setup.deviations + DEVIATIONS_COMMON})
    return [png, csv, cap, prov, *dirs.values()]


def make(out: Path, quick: bool) -> list[Path]:
    """Fig. 2 (3D, and the 2D companion); ``quick``: the 2D companion only."""
    setups = [SETUP_2D] if quick else [SETUP_3D, SETUP_2D]
    paths = []
    for setup in setups:
        paths += make_one(out, setup, threads=1)
    return paths
