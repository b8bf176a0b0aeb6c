"""Telescopic bodies (paper 3.2): springs with dampers, L^dens, actuation, collisions.

Springs are built once at set-up between every pair of particles of a body
closer than h_spr (with cKDTree), and stored as a CSR list keyed by the
particles' stable ids (``pid``), both directions, sorted by the other end's
id: particles are reordered in memory every step, so ``slot[pid]`` gives
each particle's current row. Every loop gathers per particle (no write
conflicts) and each spring is evaluated from both ends with the exactly
negated vector, so spring forces conserve momentum to round-off.

Per-body parameters are arrays indexed by phase (body k has phase k; entry
0 is unused).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .parallel import parallel_kernel

# body.ldens: variant -> (lower the threshold toward fluid, toward bodies, scale the rest
# volume by 1/L), the switches lens_density takes per phase; a rest-volume switch of 2
# scales it by 1/max(L, 1), only where the body is compressed (rest_volume_hybrid: where
# it is stretched the volume stays and the lowered threshold alone acts, as body_fluid)
LDENS_EFFECT = {"body_fluid": (1, 0, 0), "off": (0, 0, 0), "literal": (1, 1, 0),
                "rest_volume": (1, 1, 1), "rest_volume_hybrid": (1, 1, 2)}
DAMPER_RATES = ("upwind", "exact")  # body.damper: spring_forces' exact_rate 0 / 1
SPRING_RADIUS_OF = ("body", "fluid")  # body.h_spr_of: see spring_radius_of


def spring_radius_of(scene, body) -> float:
    """The connection radius h_spr (m): a ratio of the body's or the fluid's spacing."""
    return body.h_spr * (body.spacing if body.h_spr_of == "body" else scene.spacing)


@dataclass
class BodySet:
    """Springs and per-body parameters of a scene's bodies."""

    count: int  # number of bodies
    spr_start: np.ndarray  # (npid0 + 1,) int64, CSR offsets by pid
    spr_other: np.ndarray  # (nspr,) int64, pid of the other end, sorted within each row
    spr_r0: np.ndarray  # (nspr,) float64, rest length, m
    spr_group: np.ndarray  # (nspr,) int64, actuation index or -1
    k: np.ndarray  # (nb + 1,) spring coefficient per phase, N/m
    d: np.ndarray  # (nb + 1,) damper coefficient per phase, N s/m
    exact_rate: np.ndarray  # (nb + 1,) int8: 1 exact dl/dt, 0 the paper's upwind estimate
    lower_f: np.ndarray  # (nb + 1,) int8 (LDENS_EFFECT)
    lower_b: np.ndarray
    lower_v: np.ndarray
    body_pressure: np.ndarray  # (nb + 1,) int8
    collide: np.ndarray  # (nb + 1,) int8
    diameter: np.ndarray  # (nb + 1,) body spacing = initial particle diameter, m
    slot: np.ndarray  # (>= ids issued,) int64, pid -> current row; grown by map_ids only

    @property
    def springs(self) -> int:
        """Number of springs (each stored twice)."""
        return len(self.spr_other) // 2

    def map_ids(self, pid: np.ndarray, n: int, ids_issued: int) -> None:
        """Point ``slot[pid[i]]`` at row i for the first n particles.

        The one place the id -> row map is sized: ids are issued to every
        particle (fluid, wall, body, tapped), also after the bodies are built,
        so the map is grown here to hold every id issued so far
        (``ids_issued``: one past the largest). numba checks no bounds: a map
        sized anywhere else would be written past its end.
        """
        if self.slot.size < ids_issued:
            self.slot = np.zeros(max(ids_issued, 2 * self.slot.size), dtype=np.int64)
        update_slots(pid, n, self.slot)


def spring_pairs(x: np.ndarray, radius: float) -> np.ndarray:
    """Index pairs (k, 2) of points closer than ``radius`` (m), each pair once (i < j)."""
    from scipy.spatial import cKDTree

    return cKDTree(x).query_pairs(radius, output_type="ndarray").astype(np.int64)


def csr_from_pairs(pairs_pid: np.ndarray, r0: np.ndarray, group: np.ndarray, npid: int):
    """Both-direction CSR by owner pid, rows sorted by the other pid."""
    a = np.concatenate([pairs_pid[:, 0], pairs_pid[:, 1]])
    b = np.concatenate([pairs_pid[:, 1], pairs_pid[:, 0]])
    rr = np.concatenate([r0, r0])
    gg = np.concatenate([group, group])
    order = np.lexsort((b, a))
    a, b, rr, gg = a[order], b[order], rr[order], gg[order]
    start = np.zeros(npid + 1, dtype=np.int64)
    np.add.at(start, a + 1, 1)
    np.cumsum(start, out=start)
    return start, b.astype(np.int64), rr.astype(np.float64), gg.astype(np.int64)


@njit(inline="always", cache=True)
def _spring_vector(x, i, j):
    """The vector from particle i to j (m) and its length."""
    rx = x[j, 0] - x[i, 0]
    ry = x[j, 1] - x[i, 1]
    rz = x[j, 2] - x[i, 2]
    return rx, ry, rz, math.sqrt(rx * rx + ry * ry + rz * rz)


@parallel_kernel
def update_slots(pid, n, slot):
    """slot[pid[i]] = i for the live particles (after every reordering)."""
    for i in prange(n):
        slot[pid[i]] = i


@parallel_kernel
def lens_density(x, m, rho0_base, phase, pid, n, slot, spr_start, spr_other, spr_r0, dim,
                 lower_f, lower_b, lower_v, ldens, rho0, rho0_bb, vol):
    """Steps 4 and 5: L^dens (8)-(10) of every body particle and its thresholds.

    L^leng = sum_q (r0/r) W_lens / sum_q W_lens with W_lens = 1/r0, i.e.
    sum_q 1/r / sum_q 1/r0; L^dens = (L^leng)^dim. Then, by the body's
    variant, rho0 (toward fluid) and rho0_bb (toward bodies) become
    L^dens rho0_base, and the rest volume m / rho0_base becomes that over L^dens
    (``lower_v`` 1) or over max(L^dens, 1) (2: only where compressed).
    """
    nrow = spr_start.size - 1
    for i in prange(n):
        b = phase[i]
        if b <= 0:
            continue
        q = pid[i]
        L = 1.0
        if q < nrow and spr_start[q + 1] > spr_start[q]:
            s_r = 0.0
            s_r0 = 0.0
            for k in range(spr_start[q], spr_start[q + 1]):
                r = _spring_vector(x, i, slot[spr_other[k]])[3]
                s_r += 1.0 / max(r, 1e-6 * spr_r0[k])  # coincident ends: a very short spring
                s_r0 += 1.0 / spr_r0[k]
            L = (s_r / s_r0) ** dim
        ldens[i] = L
        base = rho0_base[i]
        rho0[i] = base * L if lower_f[b] else base
        rho0_bb[i] = base * L if lower_b[b] else base
        if lower_v[b] == 1:
            vol[i] = m[i] / (base * L)
        elif lower_v[b] == 2:
            vol[i] = m[i] / (base * max(L, 1.0))
        else:
            vol[i] = m[i] / base


@njit(inline="always", cache=True)
def _rate(x, v, i, j, rx, ry, rz, r, dt, exact):
    """dl/dt of the spring i-j (m/s): exact projection or the paper's upwind estimate."""
    if exact:
        return ((v[j, 0] - v[i, 0]) * rx + (v[j, 1] - v[i, 1]) * ry
                + (v[j, 2] - v[i, 2]) * rz) / r
    px = rx + (v[j, 0] - v[i, 0]) * dt
    py = ry + (v[j, 1] - v[i, 1]) * dt
    pz = rz + (v[j, 2] - v[i, 2]) * dt
    return (math.sqrt(px * px + py * py + pz * pz) - r) / dt


@parallel_kernel
def spring_forces(x, v, m, phase, pid, n, slot, spr_start, spr_other, spr_r0, spr_group,
                  group_force, group_strain, k_b, d_b, exact_rate, dt, a):
    """Step 9: add the spring-damper force (7) and actuation to a (m/s^2).

    Physical form: with r_hat pointing from i to q, the force on i is
    [k (|r| - r0) + d dl/dt + A] r_hat: a stretched or lengthening spring pulls
    i toward q (the damper only removes energy), and an actuation force A > 0
    contracts: A = group_force[g] (N), or k r0 group_force[g] when
    ``group_strain[g]`` is set (a strain: a free body contracts uniformly by
    that fraction). dt is the step's dt (s), used by the upwind dl estimate.
    """
    nrow = spr_start.size - 1
    for i in prange(n):
        b = phase[i]
        if b <= 0:
            continue
        q = pid[i]
        if q >= nrow:
            continue
        kb = k_b[b]
        db = d_b[b]
        ex = exact_rate[b] != 0
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(spr_start[q], spr_start[q + 1]):
            j = slot[spr_other[k]]
            rx, ry, rz, r = _spring_vector(x, i, j)
            if r == 0.0:
                continue  # coincident ends: no direction (the collision loop separates them)
            f = kb * (r - spr_r0[k])
            if db != 0.0:
                f += db * _rate(x, v, i, j, rx, ry, rz, r, dt, ex)
            g = spr_group[k]
            if g >= 0:
                f += group_force[g] * (kb * spr_r0[k] if group_strain[g] else 1.0)
            fx += f * rx / r
            fy += f * ry / r
            fz += f * rz / r
        inv = 1.0 / m[i]
        a[i, 0] += fx * inv
        a[i, 1] += fy * inv
        a[i, 2] += fz * inv


@parallel_kernel
def spring_energy(x, phase, pid, n, slot, spr_start, spr_other, spr_r0, k_b):
    """Elastic energy sum over springs of k (|r| - r0)^2 / 2, J (each spring once)."""
    nrow = spr_start.size - 1
    e = 0.0
    for i in prange(n):
        b = phase[i]
        q = pid[i]
        if b <= 0 or q >= nrow:
            continue
        for k in range(spr_start[q], spr_start[q + 1]):
            dl = _spring_vector(x, i, slot[spr_other[k]])[3] - spr_r0[k]
            e += 0.25 * k_b[b] * dl * dl  # half of k dl^2 / 2: seen from both ends
    return e


@njit(inline="always", cache=True)
def _connected(spr_start, spr_other, p, q):
    """Whether pids p and q share a spring (binary search in p's sorted row)."""
    if p >= spr_start.size - 1:
        return False
    lo = spr_start[p]
    hi = spr_start[p + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        if spr_other[mid] < q:
            lo = mid + 1
        else:
            hi = mid
    return lo < spr_start[p + 1] and spr_other[lo] == q


@parallel_kernel
def collision_pass(x, v, m, phase, pinned, pid, n, nb_start, nb_index, spr_start, spr_other,
                   diameter, collide, dt, corr):
    """Step 14, one pass: push apart body particles closer than their contact distance.

    Pairs of body particles not joined by a spring, closer than the mean of
    their initial diameters, are separated along the line of centres by the
    overlap, split by inverse mass (a pinned particle does not move), and
    the velocity changes by the displacement / dt (a penalty proportional to
    the overlap, inelastic). Jacobi: all corrections from the positions at
    the start of the pass, written to ``corr`` and applied by
    :func:`apply_corrections`. Returns the number of contacts found.
    """
    contacts = 0
    for i in prange(n):
        corr[i, 0] = 0.0
        corr[i, 1] = 0.0
        corr[i, 2] = 0.0
        bi = phase[i]
        if bi <= 0 or collide[bi] == 0 or pinned[i]:
            continue
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_index[k]
            bj = phase[j]
            if bj <= 0 or collide[bj] == 0:
                continue
            dc = 0.5 * (diameter[bi] + diameter[bj])
            rx = x[j, 0] - x[i, 0]
            ry = x[j, 1] - x[i, 1]
            rz = x[j, 2] - x[i, 2]
            r2 = rx * rx + ry * ry + rz * rz
            if r2 >= dc * dc or r2 == 0.0:
                continue
            if bi == bj and _connected(spr_start, spr_other, pid[i], pid[j]):
                continue
            r = math.sqrt(r2)
            w = 1.0 if pinned[j] else m[j] / (m[i] + m[j])
            s = -(dc - r) * w / r
            corr[i, 0] += s * rx
            corr[i, 1] += s * ry
            corr[i, 2] += s * rz
            contacts += 1
    return contacts


@parallel_kernel
def apply_corrections(x, v, n, dt, corr):
    """Second half of a collision pass: x += corr, v += corr / dt (a separate kernel so
    that numba cannot fuse it into the pass that reads the positions)."""
    for i in prange(n):
        if corr[i, 0] != 0.0 or corr[i, 1] != 0.0 or corr[i, 2] != 0.0:
            for ax in range(3):
                x[i, ax] += corr[i, ax]
                v[i, ax] += corr[i, ax] / dt


def spring_dt_limits(body_set: BodySet, m: np.ndarray, phase: np.ndarray, pid: np.ndarray
                     ) -> tuple[float, float]:
    """Time-step limits (s) of springs, 0.5 sqrt(m / sum_q k), and dampers, 0.5 m / sum_q d."""
    dt_k = dt_d = math.inf
    start = body_set.spr_start
    nrow = start.size - 1
    body = (phase > 0) & (pid < nrow)
    if not body.any():
        return dt_k, dt_d
    count = (start[pid[body] + 1] - start[pid[body]]).astype(float)
    has = count > 0
    mb = m[body][has].astype(float)
    count = count[has]
    ph = phase[body][has]
    k = body_set.k[ph] * count
    d = body_set.d[ph] * count
    if np.any(k > 0):
        dt_k = float(np.min(0.5 * np.sqrt(mb[k > 0] / k[k > 0])))
    if np.any(d > 0):
        dt_d = float(np.min(0.5 * mb[d > 0] / d[d > 0]))
    return dt_k, dt_d
