"""numba kernels of the point store (paper 1.3): per-pixel sorted sequences.

A sequence is a run ``seq[start : start + length]`` of handles into the
point pool, sorted by the key (z, surface id, point index), nearest first.
Each pixel owns ``cap >= length`` slots; a pixel that overflows moves to the
tail of ``seq`` with a larger capacity (its old slots become dead space,
reclaimed by :func:`compact`).
"""

import numpy as np

from engine.jit import njit, njit_sub


@njit_sub
def key_less(z, sid, idx, h, g):
    """Store order of pool handles h < g."""
    if z[h] != z[g]:
        return z[h] < z[g]
    if sid[h] != sid[g]:
        return sid[h] < sid[g]
    return idx[h] < idx[g]


@njit_sub
def _sort_run(seq, lo, hi, z, sid, idx):
    # insertion sort: sequences are short and mostly sorted
    for k in range(lo + 1, hi):
        h = seq[k]
        m = k - 1
        while m >= lo and key_less(z, sid, idx, h, seq[m]):
            seq[m + 1] = seq[m]
            m -= 1
        seq[m + 1] = h


@njit
def group_starts(sorted_pix):
    """Start offsets of equal-pixel runs in a pixel-sorted array, plus the end."""
    n = sorted_pix.shape[0]
    count = 0
    for k in range(n):
        if k == 0 or sorted_pix[k] != sorted_pix[k - 1]:
            count += 1
    starts = np.empty(count + 1, np.int64)
    c = 0
    for k in range(n):
        if k == 0 or sorted_pix[k] != sorted_pix[k - 1]:
            starts[c] = k
            c += 1
    starts[count] = n
    return starts


@njit
def relocation_need(batch_pix, starts, seq_len, seq_cap):
    """Slots needed at the tail for pixels that the batch makes overflow."""
    need = 0
    for g in range(starts.shape[0] - 1):
        p = batch_pix[starts[g]]
        m = starts[g + 1] - starts[g]
        total = seq_len[p] + m
        if total > seq_cap[p]:
            need += total + (total >> 1) + 1
    return need


@njit
def relocations(batch_pix, starts, seq_len, seq_cap, tail0):
    """Where the pixels that a batch makes overflow move (``reloc``, (groups,)
    int64, -1: stays), in group order from ``tail0`` on (deterministic), and
    the new tail."""
    ngroups = starts.shape[0] - 1
    reloc = np.full(ngroups, -1, np.int64)
    t = tail0
    for g in range(ngroups):
        p = batch_pix[starts[g]]
        total = seq_len[p] + (starts[g + 1] - starts[g])
        if total > seq_cap[p]:
            reloc[g] = t
            t += total + (total >> 1) + 1
    return reloc, t


@njit
def insert_groups(batch, batch_pix, starts, reloc, seq, seq_start, seq_len, seq_cap, z, sid, idx, groups):
    """Merge pre-sorted per-pixel runs of new handles into their sequences,
    for the groups ``groups`` = (g0, g1), g0 <= g < g1.

    ``batch`` holds new pool handles grouped by pixel (``starts`` from
    :func:`group_starts`) and sorted by key inside each group.  Pixels that
    overflow move to their slots ``reloc`` (:func:`relocations`); the caller
    made room (``relocation_need``).  Returns the number of sequence entries
    read or written (the work).  Serial: ``engine.store.pointstore`` runs chunks of the
    groups on the numba threads (``engine.jit.split_run``); the groups'
    pixels are distinct, so chunks write disjoint entries.
    """
    work = 0
    for g in range(groups[0], groups[1]):
        p = batch_pix[starts[g]]
        m = starts[g + 1] - starts[g]
        n = seq_len[p]
        s0 = seq_start[p]
        if reloc[g] >= 0:
            total = n + m
            s1 = reloc[g]
            for k in range(n):
                seq[s1 + k] = seq[s0 + k]
            seq_start[p] = s1
            seq_cap[p] = total + (total >> 1) + 1
            s0 = s1
        # merge from the back, in place
        a = n - 1
        bk = m - 1
        w = n + m - 1
        while bk >= 0:
            hb = batch[starts[g] + bk]
            if a >= 0 and key_less(z, sid, idx, hb, seq[s0 + a]):
                seq[s0 + w] = seq[s0 + a]
                a -= 1
            else:
                seq[s0 + w] = hb
                bk -= 1
            w -= 1
        seq_len[p] = n + m
        work += n + m
    return work


@njit
def remove_surface(pixels, target, seq, seq_start, seq_len, sid):
    """Drop every entry of surface ``target`` from the given (unique) pixels.

    Returns the entries read.  Serial, run in chunks like :func:`insert_groups`.
    """
    work = 0
    for g in range(pixels.shape[0]):
        p = pixels[g]
        s0 = seq_start[p]
        n = seq_len[p]
        w = 0
        for k in range(n):
            h = seq[s0 + k]
            if sid[h] != target:
                seq[s0 + w] = h
                w += 1
        seq_len[p] = w
        work += n
    return work


@njit
def layout(counts, slack, seq_start, seq_cap):
    """Contiguous layout in pixel order with ``slack`` spare slots per pixel."""
    t = 0
    for p in range(counts.shape[0]):
        seq_start[p] = t
        c = counts[p] + slack if counts[p] > 0 else 0
        seq_cap[p] = c
        t += c
    return t


@njit
def fill_runs(n, pix, seq, seq_start, seq_len):
    """Place handles 0..n-1 into their pixels' runs, in handle order (the
    order decides nothing: :func:`sort_runs` sorts each run by the total key)."""
    for h in range(n):
        p = pix[h]
        seq[seq_start[p] + seq_len[p]] = h
        seq_len[p] += 1


@njit
def sort_runs(seq, seq_start, seq_len, z, sid, idx, p0, p1):
    """Sort the sequences of pixels p0 <= p < p1 by the key (serial; chunks
    of pixels run on the numba threads, ``engine.jit.split_run``)."""
    for p in range(p0, p1):
        if seq_len[p] > 1:
            _sort_run(seq, seq_start[p], seq_start[p] + seq_len[p], z, sid, idx)


@njit
def compact(seq, seq_start, seq_len, seq_cap, slack, out):
    """Copy every sequence into ``out`` in pixel order; returns the used length."""
    t = 0
    for p in range(seq_len.shape[0]):
        n = seq_len[p]
        s0 = seq_start[p]
        for k in range(n):
            out[t + k] = seq[s0 + k]
        seq_start[p] = t
        c = n + slack if n > 0 else 0
        seq_cap[p] = c
        t += c
    return t


@njit
def canonical_order(seq, seq_start, seq_len):
    """All handles in canonical order: pixel by pixel, each sequence in key order."""
    total = 0
    for p in range(seq_len.shape[0]):
        total += seq_len[p]
    out = np.empty(total, np.int32)
    t = 0
    for p in range(seq_len.shape[0]):
        s0 = seq_start[p]
        for k in range(seq_len[p]):
            out[t] = seq[s0 + k]
            t += 1
    return out


@njit
def write_points(handles, sid, batch, pool):
    """Scatter one surface's batch (:class:`engine.store.pointstore.PointBatch`) into the
    pool slots ``handles`` (pool: :class:`engine.store.pointstore.PoolView`), as surface ``sid``."""
    z, pos, nrm, uv, sids, idx, pix, flags, tri = (pool.z, pool.pos, pool.nrm, pool.uv, pool.sid,
                                                   pool.idx, pool.pix, pool.flags, pool.tri)
    b_pix, b_z, b_pos, b_nrm, b_uv, b_flags, b_tri = (batch.pix, batch.z, batch.pos, batch.nrm,
                                                      batch.uv, batch.flags, batch.tri)
    for k in range(handles.shape[0]):
        h = handles[k]
        z[h] = b_z[k]
        for c in range(3):
            pos[h, c] = b_pos[k, c]
            nrm[h, c] = b_nrm[k, c]
        uv[h, 0] = b_uv[k, 0]
        uv[h, 1] = b_uv[k, 1]
        sids[h] = sid
        idx[h] = k
        pix[h] = b_pix[k]
        flags[h] = b_flags[k]
        tri[h] = b_tri[k]


@njit
def group_batch(handles, b_pix, b_z, order):
    """A batch's handles grouped by pixel, key order inside each group.

    ``order`` is a stable argsort of ``b_pix`` (numpy's radix sort, linear in
    the batch); it is refined here in place.  Returns (grouped handles,
    their pixels, group starts incl. the end).
    """
    n = order.shape[0]
    for k in range(1, n):  # groups are tiny: insertion sort by (z, index) inside each
        o = order[k]
        m = k - 1
        while m >= 0 and b_pix[order[m]] == b_pix[o] and (
                b_z[order[m]] > b_z[o] or (b_z[order[m]] == b_z[o] and order[m] > o)):
            order[m + 1] = order[m]
            m -= 1
        order[m + 1] = o
    grouped = np.empty(n, np.int32)
    gpix = np.empty(n, np.int32)
    for k in range(n):
        grouped[k] = handles[order[k]]
        gpix[k] = b_pix[order[k]]
    return grouped, gpix, group_starts(gpix)


@njit
def pair_edges(w, big, tstart, nt, out, lo, hi):
    """Edge neighbours of surfaces lo <= s < hi (``engine.store.meshpool.neighbours_many``):
    ``w`` (T, 3) int64 welded vertex ids of every triangle (each surface's
    its own, all below ``big``), surface s's triangles rows ``tstart[s] : tstart[s] + nt[s]``;
    ``out`` (T, 3) int32 (-1 beforehand) gets, in column e, the row of the
    one other triangle of the surface with the edge opposite vertex e, if
    exactly two have it.  A triangle with a repeated vertex pairs with
    none.  Each surface's edges are sorted on their own: no edge joins two
    surfaces."""
    for s in range(lo, hi):
        t0, n = tstart[s], nt[s]
        if n == 0:
            continue
        keys = np.empty(3 * n, np.int64)
        for t in range(n):
            a, b, c = w[t0 + t, 0], w[t0 + t, 1], w[t0 + t, 2]
            flat = a == b or b == c or c == a
            for e in range(3):
                p = w[t0 + t, (e + 1) % 3]
                q = w[t0 + t, (e + 2) % 3]
                keys[3 * t + e] = -1 - (3 * t + e) if flat else min(p, q) * big + max(p, q)
        order = np.argsort(keys)
        k = 0
        while k < 3 * n:
            m = k + 1
            while m < 3 * n and keys[order[m]] == keys[order[k]]:
                m += 1
            if m - k == 2:  # exactly two triangles share the edge
                e0, e1 = order[k], order[k + 1]
                out[t0 + e0 // 3, e0 % 3] = t0 + e1 // 3
                out[t0 + e1 // 3, e1 % 3] = t0 + e0 // 3
            k = m
