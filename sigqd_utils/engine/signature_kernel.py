"""Truncated signatures of a batch of rollouts, in parallel, bit for bit as iisignature.

Hand-written because no library does this exactly: iisignature 0.24 computes one path
after another on one core, and the faster libraries (pysiglib 4) reorder the
arithmetic, so their signatures differ from iisignature's in the last bits and the
CVT-Sig archives built on them would not reproduce (``benchmarks/peers.py``). This
kernel performs iisignature's own arithmetic (``src/calcSignature.hpp``:
``sigOfSegment`` then ``concatenateWith`` for each segment, the same products and
sums in the same order; iisignature is built without FMA contraction and numba with
fastmath off contracts none either), eight paths side by side in the SIMD lanes of one
thread (each lane doing one path's scalar arithmetic), and augments the states on the
way (``core.signature.augment``'s arithmetic) instead of writing the path first.

Levels 1..depth are stored flat, level k at ``offsets[k - 1]`` with channels**k words
in lexicographic order, as iisignature returns them.
"""

from __future__ import annotations

import numba
import numpy as np

from sigqd_utils.engine.episode import JIT

TIME_CODES = {"fraction": 0, "seconds": 1, "none": 2}  # core.signature.TIMES


LANES = 8  # paths computed side by side, one per SIMD lane (8 float64 in AVX-512)


@numba.njit(inline="always", **JIT)
def _point(paths, b0, k, lengths, time, basepoint, dt, out):
    """Point k of paths b0.. b0 + LANES as ``augment`` makes it, out (d, LANES):
    (min(k/T, 1) | min(k, T) dt | -, s_k - s_0); lanes past the batch repeat its last path."""
    for lane in range(LANES):
        b = min(b0 + lane, paths.shape[0] - 1)
        c = 0
        if time == 0:
            out[0, lane] = min(np.float64(k) / np.float64(lengths[b]), 1.0)
            c = 1
        elif time == 1:
            out[0, lane] = min(np.float64(k), np.float64(lengths[b])) * dt
            c = 1
        for i in range(paths.shape[2]):
            out[c + i, lane] = paths[b, k, i] - paths[b, 0, i] if basepoint else paths[b, k, i]


@numba.njit(inline="always", **JIT)
def _segment(delta, d, depth, offsets, seg):
    """iisignature's ``sigOfSegment``: the signature of one straight segment ``delta``
    (d, LANES), level k's word (w, p) = (delta[p] * level_{k-1}[w]) * (1 / k)."""
    for i in range(d):
        for lane in range(LANES):
            seg[i, lane] = delta[i, lane]
    for level in range(2, depth + 1):
        inv = 1.0 / level
        src, dst = offsets[level - 2], offsets[level - 1]
        i = dst
        for w in range(src, dst):
            for p in range(d):
                for lane in range(LANES):
                    seg[i, lane] = delta[p, lane] * seg[w, lane] * inv
                i += 1


@numba.njit(inline="always", **JIT)
def _concatenate(sig, seg, depth, offsets):
    """iisignature's ``concatenateWith``: sig becomes sig ⊗ seg (Chen), the highest level
    first, each from the lower levels of sig before they change."""
    for level in range(depth, 0, -1):
        dst = offsets[level - 1]
        for mine in range(level - 1, 0, -1):
            theirs = level - mine
            i = dst
            for w in range(offsets[mine - 1], offsets[mine]):
                for u in range(offsets[theirs - 1], offsets[theirs]):
                    for lane in range(LANES):
                        sig[i, lane] += seg[u, lane] * sig[w, lane]
                    i += 1
        for i in range(dst, offsets[level]):
            for lane in range(LANES):
                sig[i, lane] += seg[i, lane]


@numba.njit(parallel=True, **JIT)
def signature_batch(paths, lengths, n_points, depth, time, basepoint, dt, offsets, out):
    """Signatures of paths (B, N, S) float64 with lengths (B,), over their first
    ``n_points`` points, into out (B, offsets[depth]) float64; the channels are the time
    code's (``TIME_CODES``) plus the S states. Each thread takes LANES paths at a time;
    every lane does the scalar arithmetic of iisignature for its own path."""
    d = paths.shape[2] + (0 if time == 2 else 1)
    n = offsets[depth]
    for chunk in numba.prange((paths.shape[0] + LANES - 1) // LANES):
        b0 = chunk * LANES
        prev = np.empty((d, LANES))
        point = np.empty((d, LANES))
        delta = np.empty((d, LANES))
        seg = np.empty((n, LANES))
        sig = np.zeros((n, LANES))
        _point(paths, b0, 0, lengths, time, basepoint, dt, prev)
        for k in range(1, n_points):
            _point(paths, b0, k, lengths, time, basepoint, dt, point)
            for i in range(d):
                for lane in range(LANES):
                    delta[i, lane] = point[i, lane] - prev[i, lane]
                    prev[i, lane] = point[i, lane]
            _segment(delta, d, depth, offsets, sig if k == 1 else seg)
            if k > 1:
                _concatenate(sig, seg, depth, offsets)
        for lane in range(min(LANES, paths.shape[0] - b0)):
            for i in range(n):
                out[b0 + lane, i] = sig[i, lane]


def level_offsets(channels: int, depth: int) -> np.ndarray:
    """Where each level starts in the flat signature: (depth + 1,) int64, the last entry
    the signature's length sum(channels**k, k = 1..depth)."""
    sizes = [channels ** k for k in range(1, depth + 1)]
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
