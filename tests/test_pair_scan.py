"""Pair lists (each pair once): the pairs against cKDTree, the sums against the full lists'."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, every_thread_env
from scipy.spatial import cKDTree

from telesph import Simulation, fluid, pair_scan, scenefile, scenes
from telesph.grid import BucketGrid
from telesph.kernels import kernel_constants
from telesph.neighbour_lists import NeighbourLists
from telesph.pair_scan import PairScan, chunk_bounds

H = 0.1


def scanned(x, phase, chunk_particles, monkeypatch, wall_lists=True):
    """Bucket walls first, sort memory as the solver does, scan; returns the scan and the
    particles' original ids in the sorted rows."""
    monkeypatch.setattr(pair_scan, "CHUNK_PARTICLES", chunk_particles)
    grid = BucketGrid(3, H, reach=2)
    order = grid.assign(x, len(x), phase).copy()
    x, phase = np.ascontiguousarray(x[order]), np.ascontiguousarray(phase[order])
    grid.mark_sorted()
    scan = PairScan(grid)
    scan.scan(x, phase, wall_lists)
    return scan, x, phase, order


def cloud(dim, rng, n=1500):
    """Particles in the unit box, a fifth of them walls (phase -1), some coincident."""
    x = np.zeros((n, 3))
    x[:, :dim] = rng.random((n, dim)) ** 1.5  # denser towards the origin: uneven chunks
    x[n - 40:] = x[:40]  # coincident pairs
    phase = np.where(rng.random(n) < 0.2, -1, 0).astype(np.int32)  # as Particles keeps it
    return x, phase


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("chunk_particles", [10_000, 150])
def test_pair_lists_hold_each_pair_within_h_as_cKDTree_finds_it(dim, chunk_particles, rng,
                                                                  monkeypatch):
    x, phase = cloud(dim, rng)
    scan, x, phase, _ = scanned(x, phase, chunk_particles, monkeypatch)
    n = len(x)
    assert scan.chunks.size - 1 == (1 if chunk_particles > n else 8)
    chunk = np.searchsorted(scan.chunks, np.arange(n), side="right") - 1  # order = identity
    own, gathered = set(), set()
    start, mid, index = scan.csr()
    for i in range(n):
        row = index[start[i]:start[i + 1]]
        assert row.size == scan.totals[i] <= scan.cap
        k = mid[i] - start[i]
        if phase[i] < 0:
            assert row.size == 0  # the walls keep no rows of their own
        own.update((i, int(j)) for j in row[:k])
        gathered.update((i, int(j)) for j in row[k:])
        assert len(set(row.tolist())) == row.size  # no pair twice in a row
    tree = cKDTree(x).query_pairs(H)
    want = {(i, j) for i, j in tree if phase[i] >= 0 or phase[j] >= 0}
    # an own pair: two non-wall particles of one chunk, listed once (by the earlier)
    assert all(phase[i] >= 0 and phase[j] >= 0 and chunk[i] == chunk[j] and i < j
               for i, j in own)
    # a gathered pair: a wall, or a non-wall particle of another chunk, seen from each side
    for i, j in gathered:
        assert phase[j] < 0 or chunk[i] != chunk[j]
        assert phase[j] < 0 or (j, i) in gathered
    found = {(min(i, j), max(i, j)) for i, j in own | gathered}
    assert found == want
    assert len(own) + len({p for p in gathered if phase[p[1]] < 0}) + \
        len({p for p in gathered if phase[p[1]] >= 0}) // 2 == len(want)
    # the walls' rows: their non-wall neighbours, in cell order (ascending rows here)
    for w in np.flatnonzero(phase < 0):
        row = scan.wall_index[scan.wall_start[w]:scan.wall_start[w + 1]]
        assert np.all(np.diff(row) > 0)
        assert set(row.tolist()) == {i for i, j in gathered if j == w}


@pytest.mark.parametrize("mode", [0, 1])
def test_the_scanned_density_is_the_full_lists_density_to_round_off(mode, rng, monkeypatch):
    x, phase = cloud(3, rng)
    m = rng.uniform(0.5, 1.5, len(x))
    vol = rng.uniform(0.5, 1.5, len(x))
    kc = kernel_constants("cubic_spline", 3, H)
    rho = np.full(len(x), -1.0)
    monkeypatch.setattr(pair_scan, "CHUNK_PARTICLES", 150)
    grid = BucketGrid(3, H, reach=2)
    grid.assign(x, len(x), phase)
    PairScan(grid).scan(x, phase, False, density=(mode, m, vol, kc, rho))
    full = BucketGrid(3, H, reach=2)
    full.assign(x, len(x))
    start, index = full.neighbours(x, active=phase >= 0)
    ref = np.full(len(x), -1.0)
    fluid.density(x, m, vol, phase, len(x), start, index, kc, mode, ref)
    np.testing.assert_allclose(rho, ref, rtol=1e-13)
    assert np.all(rho[phase < 0] == -1.0)  # walls: no density of their own


def both_lists(sim, chunk_particles, monkeypatch):
    """The forces of a simulation's state over full lists and over pair lists, by pid."""
    monkeypatch.setattr(pair_scan, "CHUNK_PARTICLES", chunk_particles)
    P, k, ctx = sim.particles, sim.k, sim.ctx
    sc = sim.scene
    out = []
    before = {f: a.copy() for f, a in P.arrays.items()}  # L^dens writes vol: start both alike
    for pairs in (False, True):
        for f, a in before.items():
            P.arrays[f][...] = a
        ctx.lists = NeighbourLists(sc.dim, k.h, k.box_lo, k.box_hi, 0.0, sc.solver.sort_every,
                                   ctx.lists.wall_lists, pairs=pairs)
        sim.compute_forces()
        o = np.argsort(P["pid"])
        out.append({f: P.arrays[f][: P.n][o].copy() for f in ("rho", "p", "a", "phase")})
        if not ctx.lists.wall_lists:  # mirrored walls have no density of their own
            out[-1]["rho"] = out[-1]["rho"][out[-1]["phase"] >= 0]
    return out


@pytest.mark.parametrize("walls,pressure", [("particles", "extrapolated"),
                                            ("particles", "mirror"), ("clamp", "auto")])
@pytest.mark.parametrize("form", ["consistent", "paper"])
def test_pair_forces_are_the_full_lists_forces_to_round_off(walls, pressure, form, rng,
                                                           monkeypatch):
    sc = scenes.dam_break(dim=2, spacing=0.02, width=0.3, tank=0.6, walls=walls,
                          pressure_force=form)
    sc.walls.pressure = pressure
    sc.material.artificial_viscosity = 0.1
    sim = Simulation(sc)
    P = sim.particles
    f = P["phase"] >= 0
    P.arrays["v"][: P.n, :2][f] = rng.uniform(-1, 1, (f.sum(), 2))
    P.arrays["x"][: P.n, :2][f] += 0.2 * 0.02 * rng.uniform(-1, 1, (f.sum(), 2))
    full, pairs = both_lists(sim, 40, monkeypatch)
    scale = np.abs(full["a"]).max()
    np.testing.assert_allclose(pairs["rho"], full["rho"], rtol=1e-13)
    np.testing.assert_allclose(pairs["a"], full["a"], rtol=0, atol=1e-12 * scale)


def test_pair_forces_with_bodies_match_the_full_lists(tmp_path, monkeypatch):
    """The pair kernel is general: body particles and body-body pressure pairs too (scenes
    with bodies run full lists, so this is its check there)."""
    from kernel_pass import PROBE_2D, SETTINGS  # tests/ is on the path

    path = tmp_path / "body.toml"
    path.write_text(PROBE_2D.split("[[tap]]")[0] + SETTINGS)  # no tap: no particles added
    sim = Simulation(scenefile.load(str(path), ["body[0].body_pressure=true",
                                                "solver.density=volume",
                                                "body[0].ldens=rest_volume"]))
    sim.run(steps=3)
    assert (sim.particles["phase"] > 0).sum() > 10
    full, pairs = both_lists(sim, 40, monkeypatch)
    scale = np.abs(full["a"]).max()
    np.testing.assert_allclose(pairs["rho"], full["rho"], rtol=1e-13)
    np.testing.assert_allclose(pairs["a"], full["a"], rtol=0, atol=1e-12 * scale)


def test_pair_forces_conserve_linear_momentum(rng, monkeypatch):
    sc = scenes.dam_break(dim=3, spacing=0.05, width=0.4, tank=0.8, walls="none")
    sc.gravity = (0.0, 0.0, 0.0)
    sc.material.sound_speed = 10.0
    sim = Simulation(sc)
    P = sim.particles
    P.arrays["v"][: P.n] = rng.uniform(-1, 1, (P.n, 3))
    _, pairs = both_lists(sim, 40, monkeypatch)
    m = P["m"][np.argsort(P["pid"])]
    total = (m[:, None] * pairs["a"]).sum(axis=0)
    assert np.abs(total).max() < 1e-12 * (m[:, None] * np.abs(pairs["a"])).sum()


def test_chunks_are_powers_of_two_of_equal_counts_whatever_the_threads():
    for first, n in ((0, 999), (100, 4100), (7, 1_000_007)):
        b = chunk_bounds(first, n)
        k = b.size - 1
        assert b[0] == first and b[-1] == n and k & (k - 1) == 0 and k <= pair_scan.MAX_CHUNKS
        assert np.diff(b).max() - np.diff(b).min() <= 1
    assert chunk_bounds(0, 999).size == 2 and chunk_bounds(0, 10**6).size == 9
    # each thread's run of iterations takes chunks from both halves of the cell order
    for k in (1, 2, 4, 8):
        taken = [pair_scan.spread(i, k) for i in range(k)]
        assert sorted(taken) == list(range(k))
        assert k < 4 or (max(taken[: k // 2]) >= k // 2 and min(taken[k // 2:]) < k // 2)


THREADS_CODE = """
import numpy as np, telesph
from telesph import Simulation, pair_scan, scenes
pair_scan.CHUNK_PARTICLES = 25  # 8 chunks on a small scene
states = []
for serial, threads in [(True, 1), (False, 0)]:
    sc = scenes.dam_break(dim=2, spacing=0.02, width=0.2, tank=0.6, walls="particles",
                          serial=serial, threads=threads)
    sim = Simulation(sc)
    assert sim.ctx.lists.pairs is not None
    sim.run(steps=30)
    assert sim.ctx.lists.pairs.chunks.size == 9
    states.append(sim.particles.state())
for name in ("x", "v", "rho", "p", "a"):
    assert np.array_equal(states[0][name], states[1][name]), name
print(telesph.parallel.thread_count())
"""


def test_pair_lists_run_bitwise_the_same_serial_and_on_every_thread():
    import numba

    env = every_thread_env()
    wanted = int(env.get("NUMBA_NUM_THREADS", numba.config.NUMBA_DEFAULT_NUM_THREADS))
    r = subprocess.run([sys.executable, "-c", THREADS_CODE], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert int(r.stdout.split()[-1]) == wanted  # the threaded run had every thread
