"""The multi-threaded substep driver (``numba.prange``), used when more than one numba
thread is set and ``SHOVEL_SOIL_PARALLEL`` is on (see :mod:`soil._jit`).

Race-free by per-chunk buffers: the active pairs and bonds are split into ``nch`` equal
chunks (``nch`` = the thread count); chunk ``c`` scatters its forces and torques into its
own buffer ``buf[c]`` (n x 3). The buffers of the awake particles are zeroed in the first
parallel loop of the substep and added to the particle forces, in chunk order, in the last
one (each particle by one thread only). Bond breaks inside a chunk are only marked and are
counted afterwards in serial (:func:`soil.step.count_breaks`). Tools, neighbour-list
rebuilds, the activity lists and sleeping stay serial.

Deterministic: for a given thread count the chunk boundaries and every summation order are
fixed, so the same seed gives bit-identical results run after run, with one caveat
(measured, session 5): a process that compiles this kernel and one that loads it from
numba's cache can differ at round-off level (the fastmath code is generated differently
once the serial helpers it calls come from the cache), so compare two-thread runs made
with the same cache state. Serial runs are unaffected. The sums are grouped
differently from the serial kernel (per chunk, then across chunks), so results with two
threads differ from the serial ones at round-off level (and, the flow being chaotic, the
trajectories then drift apart like any two runs with a perturbation). Three parallel
regions per substep: kick-drift with the force reset, pairs and bonds, and the sum of the
buffers with the walls and the second half kick.
"""

from __future__ import annotations

import numpy as np

from ._jit import is_finite, njit_parallel, njit_serial, prange
from .layout import (
    C_ERR,
    C_NACT_BOND,
    C_NACT_P,
    C_NACT_PAIR,
    C_REFRESH,
    C_STEP,
    ERR_NONFINITE,
    FX,
    FY,
    II,
    IM,
    P_AL_ST,
    P_BIN_L,
    P_E_ST,
    P_ETA_R,
    P_FLOOR,
    P_G_ST,
    P_GX,
    P_GY,
    P_LDAMP,
    P_MU_ST,
    P_MUR_ST,
    P_SKIN,
    P_SLEEP,
    P_SLEEP_EVERY,
    P_WALL_F,
    P_WALL_L,
    P_WALL_R,
    TH,
    TQ,
    VX,
    VY,
    XR,
    YR,
    M,
    R,
    W,
    X,
    Y,
)
from .step import (
    _wall,
    bond_range,
    count_breaks,
    pair_range,
    place_tools,
    rebuild,
    refresh_active,
    side_forces,
    sleep_update,
    tool_forces,
)


@njit_parallel
def _kick_drift_reset(P, Q, act_p, nact, dt, half_skin2, gx, gy, buf, nch):
    """First half kick and drift, then forces set to gravity and chunk buffers zeroed.

    Returns the number of particles farther than skin/2 from their reference position.
    """
    n_far = 0
    for k in prange(nact):
        i = act_p[k]
        P[i, VX] += 0.5 * dt * P[i, FX] * P[i, IM]
        P[i, VY] += 0.5 * dt * P[i, FY] * P[i, IM]
        P[i, W] += 0.5 * dt * P[i, TQ] * P[i, II]
        P[i, X] += dt * P[i, VX]
        P[i, Y] += dt * P[i, VY]
        P[i, TH] += dt * P[i, W]
        dx = P[i, X] - P[i, XR]
        dy = P[i, Y] - P[i, YR]
        if dx * dx + dy * dy > half_skin2:
            n_far += 1
        m = P[i, M]
        P[i, FX] = m * gx
        P[i, FY] = m * gy
        P[i, TQ] = 0.0
        for c in range(nch):
            buf[c, i, 0] = 0.0
            buf[c, i, 1] = 0.0
            buf[c, i, 2] = 0.0
    return n_far


@njit_parallel
def _pairs_bonds(P, Q, pair_ij, pair_h, act_pair, npair, bond_ij, bond_p, bond_f, bond_st,
                 act_bond, nbond, prm, dt, cnt, buf, nch):
    """Pairs and bonds in ``nch`` chunks, each into its own buffer. Returns the breaks."""
    nbrk = 0
    for c in prange(nch):
        b = buf[c]
        pair_range(P, b, 0, 1, 2, pair_ij, pair_h, act_pair, (c * npair) // nch,
                   ((c + 1) * npair) // nch, prm, dt)
        nbrk += bond_range(P, b, 0, 1, 2, Q, bond_ij, bond_p, bond_f, bond_st, act_bond,
                           (c * nbond) // nch, ((c + 1) * nbond) // nch, dt, cnt, True)
    return nbrk


@njit_parallel
def _sum_walls_kick(P, wall_h, act_p, nact, prm, dt, ldamp, buf, nch):
    """Chunk buffers added (in chunk order), walls, second half kick. Returns the number of
    particles with a non-finite state. (The wall and kick bodies repeat those of
    :func:`soil.step.wall_forces` and :func:`soil.step.kick`: a per-particle helper call
    with array arguments is not inlined by LLVM and costs more than the work.)"""
    e_s = prm[P_E_ST]
    g_s = prm[P_G_ST]
    mu = prm[P_MU_ST]
    mur = prm[P_MUR_ST]
    al = prm[P_AL_ST]
    eta = prm[P_ETA_R]
    floor = prm[P_FLOOR]
    length = prm[P_BIN_L]
    use_f = prm[P_WALL_F] != 0.0
    use_l = prm[P_WALL_L] != 0.0
    use_r = prm[P_WALL_R] != 0.0
    nbad = 0
    for k in prange(nact):
        i = act_p[k]
        for c in range(nch):
            P[i, FX] += buf[c, i, 0]
            P[i, FY] += buf[c, i, 1]
            P[i, TQ] += buf[c, i, 2]
        r = P[i, R]
        if use_f:
            gap = P[i, Y] - floor
            if gap < r:
                _wall(P, wall_h, i, 0, r - gap, 0.0, -1.0, gap, e_s, g_s, mu, mur, al, eta, dt)
            else:
                wall_h[i, 0] = 0.0
                wall_h[i, 1] = 0.0
        if use_l:
            gap = P[i, X]
            if gap < r:
                _wall(P, wall_h, i, 1, r - gap, -1.0, 0.0, gap, e_s, g_s, mu, mur, al, eta, dt)
            else:
                wall_h[i, 2] = 0.0
                wall_h[i, 3] = 0.0
        if use_r:
            gap = length - P[i, X]
            if gap < r:
                _wall(P, wall_h, i, 2, r - gap, 1.0, 0.0, gap, e_s, g_s, mu, mur, al, eta, dt)
            else:
                wall_h[i, 4] = 0.0
                wall_h[i, 5] = 0.0
        fx = P[i, FX]
        fy = P[i, FY]
        tq = P[i, TQ]
        if ldamp > 0.0:
            fx -= ldamp * abs(fx) * np.sign(P[i, VX])
            fy -= ldamp * abs(fy) * np.sign(P[i, VY])
            tq -= ldamp * abs(tq) * np.sign(P[i, W])
        P[i, VX] += 0.5 * dt * fx * P[i, IM]
        P[i, VY] += 0.5 * dt * fy * P[i, IM]
        P[i, W] += 0.5 * dt * tq * P[i, II]
        if not (is_finite(P[i, X]) and is_finite(P[i, Y]) and is_finite(P[i, VX])
                and is_finite(P[i, VY]) and is_finite(P[i, W])):
            nbad += 1
    return nbad


@njit_serial
def advance_kernel_par(
    nsub, dt, P, Q, pair_ij, pair_h, nbr, mark, bond_ij, bond_p, bond_f, bond_st, brows,
    seg, seg_i, tool_q, segw, th_t, th_r, wall_h, side, seg_load, act_p, act_pair, act_bond,
    cell_start, cell_list, cell_idx, dmin, prm, cnt, buf,
):
    """:func:`soil.step.advance_kernel` with the particle, pair and bond loops in parallel.

    ``buf`` is a (nch, n, 3) float64 scratch array, ``nch`` >= 1 its chunk count.
    """
    n = P.shape[0]
    nch = buf.shape[0]
    half_skin2 = (0.5 * prm[P_SKIN]) ** 2
    gx = prm[P_GX]
    gy = prm[P_GY]
    ldamp = prm[P_LDAMP]
    sleep_on = prm[P_SLEEP] != 0.0
    every = max(int(prm[P_SLEEP_EVERY]), 1)
    side_on = side.shape[0] > 0
    if cnt[C_REFRESH] != 0:
        refresh_active(n, Q, pair_ij, nbr, mark, bond_ij, bond_st, brows, act_p, act_pair,
                       act_bond, cnt)
    for k in range(nsub):
        n_far = _kick_drift_reset(P, Q, act_p, cnt[C_NACT_P], dt, half_skin2, gx, gy, buf, nch)
        if n_far > 0:
            if not rebuild(P, Q, n, prm, act_p, cnt[C_NACT_P], cell_start, cell_list,
                           cell_idx, pair_ij, pair_h, nbr, cnt):
                return cnt[C_ERR]
        if cnt[C_REFRESH] != 0:
            # the awake set only changes at the end of a substep, so the forces just reset
            # belong to the same particles
            refresh_active(n, Q, pair_ij, nbr, mark, bond_ij, bond_st, brows, act_p, act_pair,
                           act_bond, cnt)
        place_tools(seg, seg_i, tool_q, (k + 1) * dt, segw)
        nbrk = _pairs_bonds(P, Q, pair_ij, pair_h, act_pair, cnt[C_NACT_PAIR], bond_ij, bond_p,
                            bond_f, bond_st, act_bond, cnt[C_NACT_BOND], prm, dt, cnt, buf, nch)
        if nbrk > 0:
            count_breaks(Q, bond_ij, bond_st, act_bond, cnt[C_NACT_BOND], cnt)
        tool_forces(P, Q, seg, seg_i, segw, th_t, th_r, seg_load, prm, cell_start, cell_list,
                    dt, cnt)
        if side_on:
            # serial: one cheap pass over the awake particles (adds to P before the buffers)
            side_forces(P, side, act_p, cnt[C_NACT_P], cnt)
        nbad = _sum_walls_kick(P, wall_h, act_p, cnt[C_NACT_P], prm, dt, ldamp, buf, nch)
        if nbad > 0:
            cnt[C_ERR] = ERR_NONFINITE
            return ERR_NONFINITE
        cnt[C_STEP] += 1
        if sleep_on and cnt[C_STEP] % every == 0:
            sleep_update(P, Q, n, pair_ij, act_pair, bond_ij, bond_st, act_bond, seg, segw,
                         prm, cell_start, cell_list, dmin, cnt)
        if cnt[C_REFRESH] != 0:
            refresh_active(n, Q, pair_ij, nbr, mark, bond_ij, bond_st, brows, act_p, act_pair,
                           act_bond, cnt)
    return 0

