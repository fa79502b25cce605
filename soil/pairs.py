"""The contact pair table: Verlet pairs kept in per-particle rows, updated from the moved
particles only.

Layout. A pair ``(i, j), i < j`` lives in row ``i`` of a table with ``D`` slots per
particle: slot ``p = i * D + k`` for ``k < nbr[i, ROWLEN]``, each row sorted by ``j``, so
ascending slot numbers are the lexicographic order of the pairs (the order in which the
force loops visit them: a list of slots built by scanning the rows in order is the same
sequence of pairs as the compact lexicographic list of :func:`soil.grid.build_pairs`, and
gives bit-identical force sums). ``pair_ij`` (n D, 2) holds ``(i, j)`` per slot and
``pair_h`` (n D, NPH) the contact histories and per-pair constants (``soil.layout``
``PH_*``, ``PC_*``). ``nbr`` (n, 2 + R) int64 holds per particle the row length
(``ROWLEN``), and the particles ``a < i`` whose row holds ``i`` (``REVLEN`` of them from
``REV0``, sorted): the reverse index that finds every pair of a particle in O(D).

Update (:func:`update_pairs`). Pairs are found from the particles' reference positions
``XR, YR`` (where each was when its neighbours were last searched; :func:`soil.step.rebuild`
says which particles take a new one and why no contact is missed). The particles flagged
``Q[:, MOVED]`` (those with a new reference position; the others' are unchanged since the
previous update) are visited in ascending order. For each, the 9-cell search gives the
partners within ``r_i + r_j + skin``; its row is rewritten from the partners above it
(histories carried over from the old row), and for each unmoved partner below it the pair
is inserted into, kept in or (by the reverse index) removed from that partner's row. Pairs
of two unmoved particles are not touched at all. A retired particle (in no grid cell, see
:func:`soil.grid.bin_particles`) loses all its pairs. The result equals
:func:`soil.grid.build_pairs` on the same reference positions, pair for pair and history
for history (tested), at O(moved x candidates) cost instead of O(pairs + n): the compact
list of the earlier driver copied, sorted and merged every pair (7 000 in the env, 90 % of
them between sleeping particles) at each rebuild.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit_serial
from .grid import MAX_CANDIDATES, sort_small
from .layout import (
    AWAKE,
    C_MAXREV,
    C_MAXROW,
    C_NSEARCH,
    C_REFRESH,
    MOVED,
    NPH,
    P_AL_SS,
    P_E_SS,
    P_ETA_R,
    P_G_SS,
    P_GNX,
    P_GNY,
    P_MUR_SS,
    P_SKIN,
    PC_AN,
    PC_AR,
    PC_AT,
    PC_BR,
    PC_FI,
    PC_RS,
    PC_RSTAR,
    XR,
    YR,
    M,
    R,
)

#: Columns of the ``nbr`` table: row length, reverse-index length, first reverse entry.
ROWLEN, REVLEN, REV0 = 0, 1, 2
#: Slots per particle row (pairs (i, j > i)) and per reverse index (pairs (a < i, i)).
#: Within r_i + r_j + skin (skin 1.25 r) a disk has 6-8 neighbours in a dense packing: the
#: settled beds hold at most 5 pairs in a row, a whole env episode at most 7 in a row and 8
#: in a reverse index (measured); an overflow is an error, never a lost pair. The row count
#: sets how sparse the table is in memory: 12 instead of 16 slots made the all-awake bench
#: cut 5 % and the sleeping one 12 % faster (same results: slot order is pair order).
ROW_SLOTS = 12
REV_SLOTS = 16
#: update_pairs return codes (below any change in the pair count).
TABLE_FULL = -(1 << 40)
CELL_CROWDED = -(1 << 41)


@njit_serial
def set_pair_constants(P, pair_h, p, i, j, prm) -> None:
    """Per-pair constants of the soil-soil law of slot p (pair i, j).

    With ``q = (R* delta)^(1/4)`` the damping coefficients of :func:`soil.laws.hertz_mindlin`
    factor as ``alpha sqrt(S_n m*) = alpha sqrt(2 E* m*) q``, ``alpha sqrt(S_t m*) =
    alpha sqrt(8 G* m*) q`` and ``2 eta_r sqrt(I_r k_r) = 2 eta_r sqrt(I_r 4.5 E* mu_r^2
    R*^2) q``; the constant factors depend on the pair only, so they are computed once when
    the pair enters the table and kept with its contact histories.
    """
    e_s = prm[P_E_SS]
    ri = P[i, R]
    rj = P[j, R]
    rs = ri + rj
    mi = P[i, M]
    mj = P[j, M]
    mstar = mi * mj / (mi + mj)
    rstar = ri * rj / rs
    iri = 1.4 * mi * ri * ri
    irj = 1.4 * mj * rj * rj
    iroll = iri * irj / (iri + irj)
    mur = prm[P_MUR_SS]
    br = 4.5 * e_s * mur * mur * rstar * rstar
    al = prm[P_AL_SS]
    pair_h[p, PC_RS] = rs
    pair_h[p, PC_RSTAR] = rstar
    pair_h[p, PC_FI] = ri / rs
    pair_h[p, PC_AN] = al * math.sqrt(2.0 * e_s * mstar)
    pair_h[p, PC_AT] = al * math.sqrt(8.0 * prm[P_G_SS] * mstar)
    pair_h[p, PC_BR] = br
    pair_h[p, PC_AR] = 2.0 * prm[P_ETA_R] * math.sqrt(iroll * br)


@njit_serial
def _rev_add(nbr, i, a) -> bool:
    """Insert a into the (sorted) reverse index of i; False if it is full."""
    c = nbr[i, REVLEN]
    if REV0 + c >= nbr.shape[1]:
        return False
    k = REV0 + c
    while k > REV0 and nbr[i, k - 1] > a:
        nbr[i, k] = nbr[i, k - 1]
        k -= 1
    nbr[i, k] = a
    nbr[i, REVLEN] = c + 1
    return True


@njit_serial
def _rev_remove(nbr, i, a) -> None:
    """Remove a from the (sorted) reverse index of i."""
    c = nbr[i, REVLEN]
    k = REV0
    while k < REV0 + c and nbr[i, k] != a:
        k += 1
    if k == REV0 + c:
        return
    for t in range(k, REV0 + c - 1):
        nbr[i, t] = nbr[i, t + 1]
    nbr[i, REVLEN] = c - 1


@njit_serial
def _row_insert(P, pair_ij, pair_h, nbr, a, j, prm) -> bool:
    """Insert pair (a, j) into row a at its sorted place (zero histories, new constants)."""
    d = pair_ij.shape[0] // nbr.shape[0]
    c = nbr[a, ROWLEN]
    if c >= d:
        return False
    base = a * d
    k = c
    while k > 0 and pair_ij[base + k - 1, 1] > j:
        pair_ij[base + k, 0] = a
        pair_ij[base + k, 1] = pair_ij[base + k - 1, 1]
        for q in range(NPH):
            pair_h[base + k, q] = pair_h[base + k - 1, q]
        k -= 1
    p = base + k
    pair_ij[p, 0] = a
    pair_ij[p, 1] = j
    for q in range(NPH):
        pair_h[p, q] = 0.0
    set_pair_constants(P, pair_h, p, a, j, prm)
    nbr[a, ROWLEN] = c + 1
    return True


@njit_serial
def _row_remove(pair_ij, pair_h, nbr, a, j) -> None:
    """Remove pair (a, j) from row a (the entries after it move up one slot)."""
    d = pair_ij.shape[0] // nbr.shape[0]
    c = nbr[a, ROWLEN]
    base = a * d
    k = 0
    while k < c and pair_ij[base + k, 1] != j:
        k += 1
    if k == c:
        return
    for t in range(k, c - 1):
        pair_ij[base + t, 1] = pair_ij[base + t + 1, 1]
        for q in range(NPH):
            pair_h[base + t, q] = pair_h[base + t + 1, q]
    nbr[a, ROWLEN] = c - 1


@njit_serial
def update_pairs(P, Q, n, prm, cell_start, cell_list, cell_idx, pair_ij, pair_h, nbr,
                 cnt) -> int:
    """Bring the table up to date with the reference positions (module docstring).

    Needs the particles binned at these positions (:func:`soil.grid.bin_particles`). Clears
    the ``MOVED`` flags, sets ``cnt[C_REFRESH]`` if any row or reverse index changed, and
    raises ``cnt[C_MAXROW]`` / ``cnt[C_MAXREV]`` to the longest row
    and reverse index written. Returns the change in the number of pairs, or TABLE_FULL if
    a row or reverse index is full, CELL_CROWDED if a cell neighbourhood holds more than
    MAX_CANDIDATES particles.
    """
    nx = int(prm[P_GNX])
    ny = int(prm[P_GNY])
    skin = prm[P_SKIN]
    d = pair_ij.shape[0] // n
    cand = np.empty(MAX_CANDIDATES, dtype=np.int64)
    oldj = np.empty(max(d, nbr.shape[1] - REV0), dtype=np.int64)
    oldh = np.empty((d, NPH))
    delta = 0
    changed = False
    for i in range(n):
        retired = cell_idx[i] < 0
        if Q[i, MOVED] == 0 and not (
                retired and (nbr[i, ROWLEN] > 0 or nbr[i, REVLEN] > 0)):
            continue
        # partners within the cut-off (none for a retired particle), sorted
        m = 0
        if not retired:
            cnt[C_NSEARCH] += 1
            c = cell_idx[i]
            cx = c // ny
            cy = c - cx * ny
            xi = P[i, XR]
            yi = P[i, YR]
            ri = P[i, R]
            for ix in range(max(cx - 1, 0), min(cx + 2, nx)):
                for iy in range(max(cy - 1, 0), min(cy + 2, ny)):
                    cc = ix * ny + iy
                    s0 = cell_start[cc]
                    s1 = cell_start[cc + 1]
                    if m + (s1 - s0) > MAX_CANDIDATES:
                        return CELL_CROWDED
                    for s in range(s0, s1):  # branchless append (the test is unpredictable)
                        j = cell_list[s]
                        # the pair test in (min, max) order, symmetric in i and j
                        sg = 1.0 if j > i else -1.0
                        dx = sg * (P[j, XR] - xi)
                        dy = sg * (P[j, YR] - yi)
                        cut = ri + P[j, R] + skin if j > i else P[j, R] + ri + skin
                        cand[m] = j
                        m += (j != i) & (dx * dx + dy * dy < cut * cut)
            sort_small(cand, m)
        # row i from the partners above i, histories from the old row (untouched when its
        # partners are unchanged, the common case)
        base = i * d
        nold = nbr[i, ROWLEN]
        first = 0
        while first < m and cand[first] < i:
            first += 1
        same = m - first == nold
        if same:
            for o in range(nold):
                if pair_ij[base + o, 1] != cand[first + o]:
                    same = False
                    break
        if not same:
            changed = True
            if m - first > d:
                return TABLE_FULL
            for o in range(nold):
                oldj[o] = pair_ij[base + o, 1]
                for q in range(NPH):
                    oldh[o, q] = pair_h[base + o, q]
            o = 0
            k = 0
            for a in range(first, m):
                j = cand[a]
                while o < nold and oldj[o] < j:
                    _rev_remove(nbr, oldj[o], i)
                    delta -= 1
                    o += 1
                p = base + k
                pair_ij[p, 0] = i
                pair_ij[p, 1] = j
                if o < nold and oldj[o] == j:
                    for q in range(NPH):
                        pair_h[p, q] = oldh[o, q]
                    o += 1
                else:
                    for q in range(NPH):
                        pair_h[p, q] = 0.0
                    set_pair_constants(P, pair_h, p, i, j, prm)
                    if not _rev_add(nbr, j, i):
                        return TABLE_FULL
                    if nbr[j, REVLEN] > cnt[C_MAXREV]:
                        cnt[C_MAXREV] = nbr[j, REVLEN]
                    delta += 1
                k += 1
            while o < nold:
                _rev_remove(nbr, oldj[o], i)
                delta -= 1
                o += 1
            nbr[i, ROWLEN] = k
            if k > cnt[C_MAXROW]:
                cnt[C_MAXROW] = k
        # pairs with unmoved partners below i (moved ones below i were settled from their
        # own rows, which come first): a merge of the partners found below i with the
        # reverse index (both sorted) drops the pairs no longer found and adds the new ones
        nrev = nbr[i, REVLEN]
        same = nrev == first
        if same:
            for t in range(first):
                if nbr[i, REV0 + t] != cand[t]:
                    same = False
                    break
        if not same:
            changed = True
            for t in range(nrev):
                oldj[t] = nbr[i, REV0 + t]
            t = 0
            for r in range(nrev + 1):
                a_old = oldj[r] if r < nrev else i
                while t < first and cand[t] < a_old:
                    a = cand[t]  # found, not indexed: a new pair (a, i)
                    if Q[a, MOVED] == 0:
                        if not _row_insert(P, pair_ij, pair_h, nbr, a, i, prm):
                            return TABLE_FULL
                        if not _rev_add(nbr, i, a):
                            return TABLE_FULL
                        if nbr[a, ROWLEN] > cnt[C_MAXROW]:
                            cnt[C_MAXROW] = nbr[a, ROWLEN]
                        delta += 1
                    t += 1
                if nbr[i, REVLEN] > cnt[C_MAXREV]:
                    cnt[C_MAXREV] = nbr[i, REVLEN]
                if r == nrev:
                    break
                if t < first and cand[t] == a_old:
                    t += 1  # found and indexed: kept
                elif Q[a_old, MOVED] == 0:
                    # indexed, no longer found
                    _row_remove(pair_ij, pair_h, nbr, a_old, i)
                    _rev_remove(nbr, i, a_old)
                    delta -= 1
    for i in range(n):
        Q[i, MOVED] = 0
    if changed:
        cnt[C_REFRESH] = 1  # slot numbers changed: the activity lists are stale
    return delta


def bond_rows(n: int, bond_ij: np.ndarray) -> np.ndarray:
    """Static index of the bonds by particle, for :func:`active_lists`: one int64 array
    holding ``start`` (n + 1; the bonds whose first member is i are ``start[i]`` to
    ``start[i + 1]``, which needs ``bond_ij`` sorted by its first column), ``rstart``
    (n + 1) and ``rev`` (B; the bonds whose second member is i are
    ``rev[rstart[i]:rstart[i + 1]]``).

    Raises:
        ValueError: if ``bond_ij`` is not sorted by its first column.
    """
    ij = np.asarray(bond_ij, dtype=np.int64).reshape(-1, 2)
    if ij.shape[0] and np.any(np.diff(ij[:, 0]) < 0):
        raise ValueError("bond_ij must be sorted by its first column (soil.bed.bond_pairs)")
    start = np.zeros(n + 1, dtype=np.int64)
    np.add.at(start, ij[:, 0] + 1, 1)
    rstart = np.zeros(n + 1, dtype=np.int64)
    np.add.at(rstart, ij[:, 1] + 1, 1)
    rev = np.argsort(ij[:, 1], kind="stable").astype(np.int64)
    return np.concatenate([np.cumsum(start), np.cumsum(rstart), rev])


@njit_serial
def active_lists(n, Q, pair_ij, nbr, mark, bond_ij, bond_st, brows, act_p, nact_p, act_pair,
                 act_bond, intact) -> tuple[int, int]:
    """Slots of the pairs and indices of the bonds in state ``intact`` with at least one
    awake member and no retired one, each list in ascending order; returns their numbers.

    Only the rows of the awake particles and of their pair and bond partners below them
    are visited (ascending slot order is lexicographic pair order; bonds come by first
    member, which is ascending bond order for bonds sorted by it, see :func:`bond_rows`).
    ``mark`` is an int64 scratch of n entries, all zero on entry and on return.
    """
    d = pair_ij.shape[0] // n
    r0 = n + 1
    rv = 2 * n + 2
    for k in range(nact_p):
        i = act_p[k]
        mark[i] = 1
        for r in range(nbr[i, REVLEN]):
            mark[nbr[i, REV0 + r]] = 1
        for t in range(brows[r0 + i], brows[r0 + i + 1]):
            mark[bond_ij[brows[rv + t], 0]] = 1
    kp = 0
    kb = 0
    for a in range(n):
        if mark[a] == 0:
            continue
        mark[a] = 0
        qa = Q[a, AWAKE]
        if qa < 0:
            continue
        base = a * d
        for c in range(nbr[a, ROWLEN]):
            p = base + c
            qb = Q[pair_ij[p, 1], AWAKE]
            if (qa > 0 or qb > 0) and qb >= 0:
                act_pair[kp] = p
                kp += 1
        for b in range(brows[a], brows[a + 1]):
            qb = Q[bond_ij[b, 1], AWAKE]
            if bond_st[b] == intact and (qa > 0 or qb > 0) and qb >= 0:
                act_bond[kb] = b
                kb += 1
    return kp, kb


@njit_serial
def load_rows(P, prm, n, flat_ij, flat_h, nflat, pair_ij, pair_h, nbr) -> bool:
    """Fill the table from a lexicographic list: its first ``flat_h.shape[1]`` columns (the
    contact histories), the per-pair constants computed. Returns False if a row or reverse
    index overflows."""
    d = pair_ij.shape[0] // n
    for i in range(n):
        nbr[i, ROWLEN] = 0
        nbr[i, REVLEN] = 0
    nh = flat_h.shape[1]
    for q in range(nflat):
        i = flat_ij[q, 0]
        j = flat_ij[q, 1]
        c = nbr[i, ROWLEN]
        if c >= d:
            return False
        p = i * d + c
        pair_ij[p, 0] = i
        pair_ij[p, 1] = j
        for t in range(NPH):
            pair_h[p, t] = flat_h[q, t] if t < nh else 0.0
        set_pair_constants(P, pair_h, p, i, j, prm)
        nbr[i, ROWLEN] = c + 1
        if not _rev_add(nbr, j, i):
            return False
    return True


@njit_serial
def flat_pairs(n, pair_ij, pair_h, nbr, out_ij, out_h) -> int:
    """Copy the table into a compact lexicographic list (out arrays of at least the pair
    count); returns the number of pairs."""
    d = pair_ij.shape[0] // n
    k = 0
    for i in range(n):
        for c in range(nbr[i, ROWLEN]):
            p = i * d + c
            out_ij[k, 0] = i
            out_ij[k, 1] = pair_ij[p, 1]
            for q in range(out_h.shape[1]):
                out_h[k, q] = pair_h[p, q]
            k += 1
    return k
