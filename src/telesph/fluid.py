"""SPH density (3), equations of state (4), pressure (5) and viscosity (6) forces.

All loops gather over the CSR neighbour list (no write conflicts), so they
run in parallel and give the same result at every thread count; over pair
lists (each pair once, scenes without bodies) the pressure force scatters
each pair to both particles within a chunk that one thread owns
(:func:`pair_acceleration`). Wall
particles (phase < 0) are sources only: they lend their mass to the density
sum and, in the pressure force, either mirror the pressure and density of the
particle they act on (Akinci et al. 2012) or carry their own pressure
extrapolated from the fluid around them (:func:`wall_pressure`, Adami et al.
2012); they enter the viscosity sum at zero velocity.

Modes, passed as small ints so that one compiled signature serves them all:

- density: 0 = mass summation rho_i = sum_j m_j W_ij (3, the paper's);
  1 = rest-volume summation rho_i = rho0_i sum_j (m_j / rho0_j) W_ij.
- eos: 0 = linear p = k (rho - rho0) (4); 1 = Tait p = B ((rho/rho0)^gamma - 1),
  B = rho0 c^2 / gamma (Becker & Teschner 2007). ``clamp`` sets p >= 0.
- pressure force: 0 = the paper's (5), sum_j m_j (p_i + p_j) / (2 rho_j) grad W
  (half the pressure gradient, see docs/method.md 2); 1 = the consistent
  symmetric form -rho_i sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernels import grad_over_r_and_laplacian, w_density
from .pair_scan import spread
from .parallel import WORK_PHASE_NONWALL, WORK_PHASE_WALL, balanced_ranges, parallel_kernel

# solver.density, material.eos, solver.pressure_force: the names the kernels branch on
DENSITY_MASS, DENSITY_VOLUME = 0, 1
EOS_LINEAR, EOS_TAIT = 0, 1
FORCE_PAPER, FORCE_CONSISTENT = 0, 1
DENSITY_MODES = {"mass": DENSITY_MASS, "volume": DENSITY_VOLUME}
EOS_MODES = {"linear": EOS_LINEAR, "tait": EOS_TAIT}
PRESSURE_FORMS = {"paper": FORCE_PAPER, "consistent": FORCE_CONSISTENT}
MASS_RULES = ("lattice", "spacing")  # material.mass: lattice_mass, or rho0 l^d


@parallel_kernel
def density(x, m, vol, phase, n, nb_start, nb_index, kc, mode, rho):
    """Step 3: summed density of every non-wall particle, kg/m^3.

    mode 0: rho_i = sum_j m_j W_ij; mode 1: rho_i = (m_i / V_i) sum_j V_j W_ij
    with V the rest volumes ``vol`` (m^d).
    """
    w0 = w_density(0.0, kc)
    ranges = balanced_ranges(phase, n, WORK_PHASE_NONWALL)
    for t in prange(ranges.size - 1):
        for i in range(ranges[t], ranges[t + 1]):
            if phase[i] < 0:
                continue
            s = (m[i] if mode == DENSITY_MASS else vol[i]) * w0
            for k in range(nb_start[i], nb_start[i + 1]):
                j = nb_index[k]
                rx = x[i, 0] - x[j, 0]
                ry = x[i, 1] - x[j, 1]
                rz = x[i, 2] - x[j, 2]
                w = w_density(math.sqrt(rx * rx + ry * ry + rz * rz), kc)
                s += (m[j] if mode == DENSITY_MASS else vol[j]) * w
            rho[i] = s if mode == DENSITY_MASS else m[i] / vol[i] * s


@njit(inline="always", cache=True)
def _eos(rho, rho0, eos, stiffness, gamma, clamp):
    if eos == EOS_LINEAR:
        p = stiffness * (rho - rho0)
    else:
        x = rho / rho0
        if gamma == 7.0:
            x2 = x * x
            xg = x2 * x2 * x2 * x  # the usual gamma by multiplications, not pow
        else:
            xg = x**gamma
        p = rho0 * stiffness / gamma * (xg - 1.0)
    if clamp and p < 0.0:
        p = 0.0
    return p


@parallel_kernel
def pressure(rho, rho0, rho0_bb, phase, n, eos, stiffness, gamma, clamp, p, p_bb):
    """Step 6: pressure from the equation of state, Pa.

    ``p`` uses the threshold ``rho0`` (what fluid sees), ``p_bb`` the body-body
    threshold ``rho0_bb`` (body particles only). Linear: p = c^2 (rho - rho0),
    ``stiffness`` = c^2 (m^2/s^2); Tait: B = rho0 c^2 / gamma.
    """
    for i in prange(n):
        if phase[i] < 0:
            p[i] = 0.0
            p_bb[i] = 0.0
            continue
        p[i] = _eos(rho[i], rho0[i], eos, stiffness, gamma, clamp)
        if phase[i] > 0:
            p_bb[i] = _eos(rho[i], rho0_bb[i], eos, stiffness, gamma, clamp)
        else:
            p_bb[i] = p[i]


@njit(inline="always", cache=True)
def _eos_density(p, rho0, eos, stiffness, gamma):
    """The inverse of :func:`_eos` (without the clamp): the density at pressure p.

    Floored at rho0 / 2 (a tension the EOS cannot reach otherwise), which keeps
    p / rho^2 finite in the pressure force.
    """
    if eos == EOS_LINEAR:
        rho = rho0 + p / stiffness
    else:
        base = 1.0 + gamma * p / (rho0 * stiffness)
        rho = rho0 * base ** (1.0 / gamma) if base > 0.0 else 0.0
    return max(rho, 0.5 * rho0)


@parallel_kernel
def wall_pressure(x, rho, p, rho0, phase, n, nb_start, nb_index, kc, g, eos, stiffness, gamma,
                  clamp, out_rho, out_p):
    """Pressure (Pa) and density (kg/m^3) of every wall particle from its neighbours.

    Adami, Hu & Adams 2012 (JCP 231, eq. 27) for static walls (a_w = 0):
    p_w = (sum_f p_f W_wf + g . sum_f rho_f (x_w - x_f) W_wf) / sum_f W_wf over
    the non-wall neighbours f (fluid and body particles), so that a wall under
    a column at rest carries the pressure the column would have at its depth;
    rho_w from the inverse EOS at the wall's rest density ``rho0``. ``clamp``
    sets p_w >= 0, as for the fluid. A wall particle without such neighbours
    (or without a neighbour list) gets p_w = 0, rho_w = rho0. The kernel is
    the density kernel W; ``g`` is the gravity (3,) m/s^2.
    """
    ranges = balanced_ranges(phase, n, WORK_PHASE_WALL)
    for t in prange(ranges.size - 1):
        for i in range(ranges[t], ranges[t + 1]):
            if phase[i] >= 0:
                continue
            sw = 0.0
            sp = 0.0
            sg = 0.0
            for k in range(nb_start[i], nb_start[i + 1]):
                j = nb_index[k]
                if phase[j] < 0:
                    continue
                rx = x[i, 0] - x[j, 0]
                ry = x[i, 1] - x[j, 1]
                rz = x[i, 2] - x[j, 2]
                w = w_density(math.sqrt(rx * rx + ry * ry + rz * rz), kc)
                sw += w
                sp += p[j] * w
                sg += rho[j] * (g[0] * rx + g[1] * ry + g[2] * rz) * w
            pw = (sp + sg) / sw if sw > 0.0 else 0.0
            if clamp and pw < 0.0:
                pw = 0.0
            out_p[i] = pw
            out_rho[i] = _eos_density(pw, rho0[i], eos, stiffness, gamma)


@njit(inline="always", cache=True)
def _pair_inputs(i, j, wall, wall_own, body_i, rho, rhoi, p, p_bb, q, q_bb, v, vi0, vi1, vi2,
                 phase, body_pressure):
    """What pair (i, j) of the pressure force uses: (rho_j, qs, ps, v_ij (3), push).

    qs = p_i / rho_i^2 + p_j / rho_j^2 (the consistent form), ps = p_i + p_j; a
    wall neighbour mirrors i's p and rho unless ``wall_own`` and is at rest; a
    pair of body particles uses p_bb and pushes only if both bodies have
    ``body_pressure``.
    """
    push = True
    if wall:
        rhoj = rho[j] if wall_own else rhoi
        qs = q[i] + (q[j] if wall_own else q[i])
        ps = p[i] + (p[j] if wall_own else p[i])
        return rhoj, qs, ps, vi0, vi1, vi2, push
    if body_i and phase[j] > 0:
        qs = q_bb[i] + q_bb[j]
        ps = p_bb[i] + p_bb[j]
        push = body_pressure[phase[i]] != 0 and body_pressure[phase[j]] != 0
    else:
        qs = q[i] + q[j]
        ps = p[i] + p[j]
    return rho[j], qs, ps, vi0 - v[j, 0], vi1 - v[j, 1], vi2 - v[j, 2], push


@parallel_kernel
def pressure_viscosity_acceleration(x, v, m, rho, p, p_bb, phase, n, nb_start, nb_index, kc,
                                    form, mu, av, wall_viscosity, wall_own, body_pressure, q,
                                    q_bb, a):
    """Steps 7, 8 and the first half of 11: a_i = (f_press + f_vis) / rho_i, m/s^2.

    ``mu`` is the dynamic viscosity nu * rho0 (Pa s). ``av`` = alpha c h (m^2/s) is
    Monaghan's (1992) artificial viscosity, a_i -= sum_j m_j Pi_ij grad W with
    Pi_ij = -av (v_ij . r_ij) / ((r^2 + 0.01 h^2) (rho_i + rho_j) / 2) on every pair the
    pressure acts on that approaches (v_ij . r_ij < 0; walls at rest); 0: none. Wall
    neighbours mirror p_i and rho_i or, when ``wall_own`` is set, bring their own p and rho
    (:func:`wall_pressure`); when ``wall_viscosity`` is set they act as no-slip
    particles at rest in the viscosity sum. A pair of body particles uses
    ``p_bb`` and feels pressure only when ``body_pressure[phase]`` is set for
    both bodies (int8 per phase); every other pair uses ``p``. ``q``, ``q_bb``
    (capacity,) are scratch: they receive p / rho^2 and p_bb / rho^2 (m^5 / (kg s^2)),
    computed once per particle instead of once per pair (the same numbers).
    """
    for i in prange(n):
        rr = rho[i] * rho[i]
        q[i] = p[i] / rr
        q_bb[i] = p_bb[i] / rr
    eps2 = (1e-9 * kc[1]) ** 2
    av_eps = 0.01 * kc[1] * kc[1]
    ranges = balanced_ranges(phase, n, WORK_PHASE_NONWALL)
    for t in prange(ranges.size - 1):
        for i in range(ranges[t], ranges[t + 1]):
            a[i, 0] = 0.0
            a[i, 1] = 0.0
            a[i, 2] = 0.0
            if phase[i] < 0:
                continue
            rhoi = rho[i]
            xi0 = x[i, 0]
            xi1 = x[i, 1]
            xi2 = x[i, 2]
            vi0 = v[i, 0]
            vi1 = v[i, 1]
            vi2 = v[i, 2]
            body_i = phase[i] > 0
            ax = 0.0
            ay = 0.0
            az = 0.0
            for k in range(nb_start[i], nb_start[i + 1]):
                j = nb_index[k]
                rx = xi0 - x[j, 0]
                ry = xi1 - x[j, 1]
                rz = xi2 - x[j, 2]
                r2 = rx * rx + ry * ry + rz * rz
                if r2 < eps2:
                    continue  # coincident: no direction to push along
                r = math.sqrt(r2)
                wall = phase[j] < 0
                rhoj, qs, ps, dvx, dvy, dvz, push = _pair_inputs(
                    i, j, wall, wall_own, body_i, rho, rhoi, p, p_bb, q, q_bb, v, vi0, vi1, vi2,
                    phase, body_pressure)
                # grad_i W(|x_i - x_j|) = W'(r) (x_i - x_j) / r = g (x_i - x_j)
                g, lap = grad_over_r_and_laplacian(r, kc)
                if push:
                    if form == FORCE_PAPER:
                        c = -m[j] * ps / (2.0 * rhoj * rhoi)
                    else:
                        c = -m[j] * qs
                    if av != 0.0:
                        vr = dvx * rx + dvy * ry + dvz * rz
                        if vr < 0.0:
                            c += m[j] * av * vr / ((r2 + av_eps) * 0.5 * (rhoi + rhoj))
                    cg = c * g
                    ax += cg * rx
                    ay += cg * ry
                    az += cg * rz
                if mu != 0.0 and (not wall or wall_viscosity):
                    cv = mu * m[j] / (rhoj * rhoi) * lap
                    ax -= cv * dvx
                    ay -= cv * dvy
                    az -= cv * dvz
            a[i, 0] = ax
            a[i, 1] = ay
            a[i, 2] = az


@njit(inline="always", cache=True)
def _pair_factors(r2, r, rhoi, rhoj, iri, irj, qs, ps, vr, kc, form, av, av_eps, mu, push,
                  viscous):
    """(fp, fv) of a pair, symmetric in i and j: i's acceleration from j is
    m_j (fp r_ij - fv v_ij), j's from i minus m_i times the same. The terms of
    :func:`pressure_viscosity_acceleration` with the mass factored out, the
    inverse densities ``iri``, ``irj`` given (multiplications for divisions)
    and the artificial viscosity branch-free (its sign is a coin toss per pair)."""
    g, lap = grad_over_r_and_laplacian(r, kc)
    fp = 0.0
    if push:
        if form == FORCE_PAPER:
            c = -0.5 * ps * (iri * irj)
        else:
            c = -qs
        if av != 0.0:
            c += av * min(vr, 0.0) / ((r2 + av_eps) * 0.5 * (rhoi + rhoj))
        fp = c * g
    fv = mu * (iri * irj) * lap if mu != 0.0 and viscous else 0.0
    return fp, fv


@parallel_kernel
def pair_acceleration(x, v, m, rho, p, p_bb, phase, n, order, chunks, rows, cap, owns, totals,
                      kc, form, mu, av, wall_viscosity, wall_own, body_pressure, q, q_bb,
                      inv_rho, a):
    """:func:`pressure_viscosity_acceleration` over pair lists (:mod:`telesph.pair_scan`:
    ``rows``, ``cap``, ``owns``, ``totals``): each own pair evaluated once and added to both
    particles, the gathered pairs (walls, other chunks) to the row's particle only; one
    thread per chunk. The same sums to round-off, in another order; the same at every
    thread count. ``inv_rho`` (capacity,) is scratch too: 1 / rho."""
    for i in prange(n):
        rr = rho[i] * rho[i]
        q[i] = p[i] / rr
        q_bb[i] = p_bb[i] / rr
        inv_rho[i] = 1.0 / rho[i]
        a[i, 0] = 0.0
        a[i, 1] = 0.0
        a[i, 2] = 0.0
    eps2 = (1e-9 * kc[1]) ** 2
    av_eps = 0.01 * kc[1] * kc[1]
    for c in prange(chunks.size - 1):
        t = spread(c, chunks.size - 1)
        for s in range(chunks[t], chunks[t + 1]):
            i = order[s]
            rhoi = rho[i]
            iri = inv_rho[i]
            mi = m[i]
            vi0 = v[i, 0]
            vi1 = v[i, 1]
            vi2 = v[i, 2]
            body_i = phase[i] > 0
            ax = 0.0
            ay = 0.0
            az = 0.0
            base = i * cap
            own = owns[i]
            for k in range(totals[i]):
                j = rows[base + k] if k < own else rows[base + cap - 1 - (k - own)]
                rx = x[i, 0] - x[j, 0]
                ry = x[i, 1] - x[j, 1]
                rz = x[i, 2] - x[j, 2]
                r2 = rx * rx + ry * ry + rz * rz
                if r2 < eps2:
                    continue  # coincident: no direction to push along
                wall = phase[j] < 0
                rhoj, qs, ps, dvx, dvy, dvz, push = _pair_inputs(
                    i, j, wall, wall_own, body_i, rho, rhoi, p, p_bb, q, q_bb, v, vi0, vi1, vi2,
                    phase, body_pressure)
                irj = iri if wall and not wall_own else inv_rho[j]
                vr = dvx * rx + dvy * ry + dvz * rz
                fp, fv = _pair_factors(r2, math.sqrt(r2), rhoi, rhoj, iri, irj, qs, ps, vr, kc,
                                       form, av, av_eps, mu, push, not wall or wall_viscosity)
                ex = fp * rx - fv * dvx
                ey = fp * ry - fv * dvy
                ez = fp * rz - fv * dvz
                mj = m[j]
                ax += mj * ex
                ay += mj * ey
                az += mj * ez
                if k < own:  # an own pair: j's share
                    a[j, 0] -= mi * ex
                    a[j, 1] -= mi * ey
                    a[j, 2] -= mi * ez
            a[i, 0] += ax
            a[i, 1] += ay
            a[i, 2] += az


@parallel_kernel
def add_gravity(a, phase, pinned, n, g):
    """Step 10: add the external acceleration g (3,) m/s^2 to every moving particle."""
    for i in prange(n):
        if phase[i] < 0 or pinned[i]:
            continue
        a[i, 0] += g[0]
        a[i, 1] += g[1]
        a[i, 2] += g[2]


def lattice_mass(rest_density: float, spacing: float, dim: int, kc: np.ndarray) -> float:
    """Particle mass (kg) that puts a regular lattice of ``spacing`` exactly at ``rest_density``."""
    from .kernels import lattice_sum

    return rest_density / lattice_sum(kc, dim, spacing)
