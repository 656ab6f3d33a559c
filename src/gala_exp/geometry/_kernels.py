"""Compiled CPU kernels of the point-cloud paths (numba, already installed with robosuite).

The batched torch paths spend most of their time moving data that is then thrown away: a (B, 4N) bank posed to
keep N of it, a (B, F, 3, 3) corner tensor gathered for a binary search, fresh pages faulted in for every
temporary. The kernels below do per point only the arithmetic that point needs, one frame after another, in
caches: posing the drawn bank points (eq. 18-19) and sampling a mesh's surface by area (App. A-a). Their random
numbers are drawn by the caller with torch (the ``torch.Generator`` fixes the stream, as on any device), and they
are checked against the torch paths they replace (tests/geometry).

Compiled on first use (a few seconds) and cached beside this file (``cache=True``); serial (the data pipeline's
caller decides the threads).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["forward_kinematics", "pose_drawn", "pose_indices", "surface_sample"]


@numba.njit(cache=True, nogil=True)
def forward_kinematics(dq, sn, c1, A, Bk, Ck, St, D, col, kind, parent, order, select, out):  # pragma: no cover
    """``_Kinematics.__call__`` frame by frame: out (B, len(select), 3, 4) = [R | t] of the selected frames.

    dq (B, J): joint values minus their reference, sn and c1 (B, J) their sines and 1 - cosines (computed by the
    caller with torch, so that they round as the torch path's do). Per chain frame f (F of them): A, Bk, Ck
    (F, 3, 3), St, D (F, 3), col (F,) its joint's column, kind (F,) 0 fixed / 1 revolute / 2 prismatic, parent
    (F,) (-1 at the root); ``order`` (F,) lists parents before children. Local ``R = A + sin θ Bk + (1 - cos θ)
    Ck``, ``t = St + d D``; world = parent's world times local, summed in the torch path's order.
    """
    B = dq.shape[0]
    F = A.shape[0]
    Rw = np.empty((F, 3, 3), A.dtype)
    tw = np.empty((F, 3), A.dtype)
    Rl = np.empty((3, 3), A.dtype)
    tl = np.empty(3, A.dtype)
    for b in range(B):
        for f in order:
            if kind[f] == 1:
                sf, cf = sn[b, col[f]], c1[b, col[f]]
                for i in range(3):
                    for j in range(3):
                        Rl[i, j] = A[f, i, j] + Bk[f, i, j] * sf + Ck[f, i, j] * cf
                    tl[i] = St[f, i]
            elif kind[f] == 2:
                d = dq[b, col[f]]
                for i in range(3):
                    for j in range(3):
                        Rl[i, j] = A[f, i, j]
                    tl[i] = St[f, i] + D[f, i] * d
            else:
                for i in range(3):
                    for j in range(3):
                        Rl[i, j] = A[f, i, j]
                    tl[i] = St[f, i]
            p = parent[f]
            if p < 0:
                for i in range(3):
                    for j in range(3):
                        Rw[f, i, j] = Rl[i, j]
                    tw[f, i] = tl[i]
            else:
                for i in range(3):
                    for j in range(3):
                        Rw[f, i, j] = Rw[p, i, 0] * Rl[0, j] + Rw[p, i, 1] * Rl[1, j] + Rw[p, i, 2] * Rl[2, j]
                    tw[f, i] = tw[p, i] + Rw[p, i, 0] * tl[0] + Rw[p, i, 1] * tl[1] + Rw[p, i, 2] * tl[2]
        for m in range(select.shape[0]):
            f = select[m]
            for i in range(3):
                for j in range(3):
                    out[b, m, i, j] = Rw[f, i, j]
                out[b, m, i, 3] = tw[f, i]


@numba.njit(cache=True, nogil=True)
def pose_drawn(words, bits, k, bank, links, T, out, idx_out):  # pragma: no cover - compiled
    """One point per stratum of k consecutive bank points, posed by its link's transform.

    words (B, W) int64: the draw. With ``bits`` > 0 (k a power of two) each word holds ``per = 32 // bits`` fields
    of ``bits`` bits, low bits first: stratum s of frame b takes field s % per of word s // per (the layout of
    ``EndEffector.stratified_indices``); with ``bits == 0`` words (B, n) are the offsets themselves.
    bank (M, 3), links (M,) int64: the bank points in their link frames and their links. T (B, L, 4, 4): link
    transforms. out (B, n, 3): ``R p + t`` with the products summed in the order x0 R_j0 + x1 R_j1 + x2 R_j2 + t_j.
    idx_out (B, n) int64 or (0, 0): the bank index of every point, when wanted.
    """
    B, n = out.shape[0], out.shape[1]
    want_idx = idx_out.shape[0] > 0
    mask = k - 1
    per = 32 // bits if bits > 0 else 1
    for b in range(B):
        current = -1  # the link whose transform is in r00 .. t2 (strata come in bank order: links change rarely)
        r00 = r01 = r02 = r10 = r11 = r12 = r20 = r21 = r22 = t0 = t1 = t2 = bank[0, 0]
        s = 0
        for w in range(words.shape[1]):
            word = words[b, w]
            for _ in range(per):
                if s >= n:
                    break
                if bits > 0:
                    r = word & mask
                    word >>= bits
                else:
                    r = word
                i = s * k + r
                link = links[i]
                if link != current:
                    current = link
                    r00, r01, r02, t0 = T[b, link, 0, 0], T[b, link, 0, 1], T[b, link, 0, 2], T[b, link, 0, 3]
                    r10, r11, r12, t1 = T[b, link, 1, 0], T[b, link, 1, 1], T[b, link, 1, 2], T[b, link, 1, 3]
                    r20, r21, r22, t2 = T[b, link, 2, 0], T[b, link, 2, 1], T[b, link, 2, 2], T[b, link, 2, 3]
                p0, p1, p2 = bank[i, 0], bank[i, 1], bank[i, 2]
                out[b, s, 0] = p0 * r00 + p1 * r01 + p2 * r02 + t0
                out[b, s, 1] = p0 * r10 + p1 * r11 + p2 * r12 + t1
                out[b, s, 2] = p0 * r20 + p1 * r21 + p2 * r22 + t2
                if want_idx:
                    idx_out[b, s] = i
                s += 1


@numba.njit(cache=True, nogil=True)
def pose_indices(idx, bank, links, T, out):  # pragma: no cover - compiled
    """Bank points ``idx`` (B, n) posed by their links' transforms T (B, L, 4, 4) into out (B, n, 3) (any draw)."""
    B, n = idx.shape
    for b in range(B):
        for s in range(n):
            i = idx[b, s]
            link = links[i]
            p0, p1, p2 = bank[i, 0], bank[i, 1], bank[i, 2]
            for j in range(3):
                out[b, s, j] = p0 * T[b, link, j, 0] + p1 * T[b, link, j, 1] + p2 * T[b, link, j, 2] + T[b, link, j, 3]


@numba.njit(cache=True, nogil=True)
def surface_sample(vertices, faces, u, out, face_out, w_out, valid_out):  # pragma: no cover - compiled
    """Area-weighted points on B meshes of one topology, from pre-drawn uniforms (``sample_surface``'s rule).

    vertices (B, V, 3), faces (F, 3) int64, u (B, n, 3) in [0, 1) of the vertices' dtype. Point j of mesh b takes
    the first face whose cumulative area (summed in float64) exceeds ``u[b, j, 0] * total`` — found through a guide
    table of G >= F buckets (bucket g starts the search at the first face whose cumulative area exceeds g / G of
    the total, so a search walks about one face), the face a binary search gives — then, in the vertices' dtype,
    ``(1 - √u1) a + √u1 (1 - u2) b + √u1 u2 c`` summed left to right. A mesh whose total area is not finite and
    positive gets zero points and face 0. Writes out (B, n, 3) and valid_out (B,) bool, and where they are not
    empty face_out (B, n) int64 and w_out (B, n, 3) (the three weights).
    """
    B, n = u.shape[0], u.shape[1]
    F = faces.shape[0]
    G = 1
    while G < F:
        G *= 2
    one = np.ones(1, u.dtype)[0]
    want_faces, want_w = face_out.shape[0] > 0, w_out.shape[0] > 0
    cdf = np.empty(F, np.float64)
    guide = np.empty(G, np.int64)
    for b in range(B):
        vb = vertices[b]
        acc = 0.0
        for f in range(F):
            a, c, d = faces[f, 0], faces[f, 1], faces[f, 2]
            a0, a1, a2 = np.float64(vb[a, 0]), np.float64(vb[a, 1]), np.float64(vb[a, 2])
            e0, e1, e2 = vb[c, 0] - a0, vb[c, 1] - a1, vb[c, 2] - a2
            g0, g1, g2 = vb[d, 0] - a0, vb[d, 1] - a1, vb[d, 2] - a2
            x = e1 * g2 - e2 * g1
            y = e2 * g0 - e0 * g2
            z = e0 * g1 - e1 * g0
            acc += 0.5 * np.sqrt(x * x + y * y + z * z)
            cdf[f] = acc
        total = acc
        valid_out[b] = np.isfinite(total) and total > 0.0
        if not valid_out[b]:
            for j in range(n):
                out[b, j, 0] = 0.0
                out[b, j, 1] = 0.0
                out[b, j, 2] = 0.0
                if want_faces:
                    face_out[b, j] = 0
                if want_w:
                    w_out[b, j, 0] = 0.0
                    w_out[b, j, 1] = 0.0
                    w_out[b, j, 2] = 0.0
            continue
        f = 0
        for g in range(G):
            threshold = (g / G) * total  # g / G is exact (G a power of two): u0 >= g / G gives u0 total >= this
            while f < F - 1 and cdf[f] <= threshold:
                f += 1
            guide[g] = f
        for j in range(n):
            u0 = np.float64(u[b, j, 0])
            x = u0 * total
            g = int(u0 * G)
            if g > G - 1:
                g = G - 1
            f = guide[g]
            while f < F - 1 and cdf[f] <= x:
                f += 1
            su = np.sqrt(u[b, j, 1])
            w0 = one - su
            w1 = su * (one - u[b, j, 2])
            w2 = su * u[b, j, 2]
            if want_faces:
                face_out[b, j] = f
            if want_w:
                w_out[b, j, 0] = w0
                w_out[b, j, 1] = w1
                w_out[b, j, 2] = w2
            a, c, d = faces[f, 0], faces[f, 1], faces[f, 2]
            for k in range(3):
                out[b, j, k] = w0 * vb[a, k] + w1 * vb[c, k] + w2 * vb[d, k]
