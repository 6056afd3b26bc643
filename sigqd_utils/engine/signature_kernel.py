"""Truncated signatures of a batch of rollouts, in parallel, bit for bit as iisignature.

Hand-written because no library does this exactly: iisignature 0.24 computes one path
after another on one core, and the faster libraries (pysiglib 4) reorder the
arithmetic, so their signatures differ from iisignature's in the last bits and the
CVT-Sig archives built on them would not reproduce (``benchmarks/peers.py``). This
kernel performs iisignature's own arithmetic (``src/calcSignature.hpp``:
``sigOfSegment`` then ``concatenateWith`` for each segment, the same products and
sums in the same order; iisignature is built without FMA contraction and numba with
fastmath off contracts none either), eight paths side by side in one thread, and
augments the states on the way (``core.signature.augment``'s arithmetic) instead of
writing the path first. The eight lanes of each product and sum are one vector
instruction (``_add_product``, ``_scaled_product``, ``_add_row``: LLVM IR written here,
as numba leaves LLVM's SLP vectoriser off and could not prove the rows apart anyway):
each lane is still its path's IEEE product and sum, so the bits do not change. At depth 3
(every profile's) one segment's levels are fused (``_extend_depth3``): each coefficient
takes its products and sums in iisignature's order with the running sum in a register,
instead of one pass over the coefficients per term.

Levels 1..depth are stored flat, level k at ``offsets[k - 1]`` with channels**k words
in lexicographic order, as iisignature returns them.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from sigqd_utils.engine.libm import JIT

# the path's time channel (issue 11's switch): t = k / T (the paper's), t = k * dt in
# seconds, or none (the states alone); the kernel takes a time's index in TIMES
TIMES = ("fraction", "seconds", "none")
LANES = 8  # paths side by side in one thread, one vector (4 and 16 measured slower)


@numba.njit(inline="always", **JIT)
def _point(paths, lane_paths, k, lengths, time, basepoint, dt, out):
    """Point k of the paths ``lane_paths`` (LANES,) as ``augment`` makes it, into out
    (d, LANES): (min(k/T, 1) | min(k, T) dt | -, s_k - s_0)."""
    for lane in range(LANES):
        b = lane_paths[lane]
        c = 0
        if time == 0:
            out[0, lane] = min(np.float64(k) / np.float64(lengths[b]), 1.0)
            c = 1
        elif time == 1:
            out[0, lane] = min(np.float64(k), np.float64(lengths[b])) * dt
            c = 1
        for i in range(paths.shape[2]):
            out[c + i, lane] = paths[b, k, i] - paths[b, 0, i] if basepoint else paths[b, k, i]


@numba.njit(**JIT)
def moving_ends(paths, bits, lengths, n_points):
    """Per path (B,), the last point that can change its signature: past max(T, the last
    point whose state differs in any bit from the one before), every segment is zero (the
    padding ``rollout`` writes). A path whose constant tail is not finite ends at
    n_points - 1 (no shortcut)."""
    ends = np.empty(paths.shape[0], dtype=np.int64)
    for b in range(paths.shape[0]):
        k = n_points - 1
        while k > lengths[b]:
            same = True
            for i in range(paths.shape[2]):
                if bits[b, k, i] != bits[b, k - 1, i]:
                    same = False
            if not same:
                break
            k -= 1
        finite = True
        for i in range(paths.shape[2]):
            if not np.isfinite(paths[b, k, i]):
                finite = False
        ends[b] = k if finite else n_points - 1
    return ends


def _lane_row(context, builder, array_type, array, row_type, row):
    """A pointer to row ``row`` of a C-contiguous (n, LANES) float64 array as one
    <LANES x double>."""
    vector = ir.VectorType(ir.DoubleType(), LANES).as_pointer()
    data = context.make_array(array_type)(context, builder, array).data
    row = context.cast(builder, row, row_type, types.intp)
    start = builder.mul(row, ir.Constant(row.type, LANES))
    return builder.bitcast(builder.gep(data, [start]), vector)


def _lane_rows(context, builder, sig, args):
    """The (array, row) pairs of an intrinsic's arguments -> a pointer to each row as one
    <LANES x double> (the arrays C-contiguous (n, LANES) float64)."""
    return [_lane_row(context, builder, sig.args[k], args[k], sig.args[k + 1], args[k + 1])
            for k in range(0, len(args) - 1, 2)]


def _splat(builder, value):
    """<LANES x double> with every lane ``value``."""
    vector = ir.VectorType(ir.DoubleType(), LANES)
    one = builder.insert_element(ir.Constant(vector, ir.Undefined), value,
                                 ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(one, ir.Constant(vector, ir.Undefined), ir.Constant(
        ir.VectorType(ir.IntType(32), LANES), [0] * LANES))


def _check_lane_arrays(*arrays):
    for a in arrays:
        if not (isinstance(a, types.Array) and a.ndim == 2 and a.layout == "C"
                and a.dtype == types.float64):
            raise TypeError(f"lane rows need C-contiguous 2-d float64 arrays, got {a}")


@intrinsic
def _add_product(typingctx, dst, i, a, u, b, w):
    """dst[i, :] += a[u, :] * b[w, :] over the lanes: one vector multiply, one add."""
    _check_lane_arrays(dst, a, b)

    def codegen(context, builder, sig, args):
        d, x, y = _lane_rows(context, builder, sig, args)
        product = builder.fmul(builder.load(x, align=8), builder.load(y, align=8))
        builder.store(builder.fadd(builder.load(d, align=8), product), d, align=8)
        return context.get_dummy_value()
    return types.void(dst, i, a, u, b, w), codegen


@intrinsic
def _scaled_product(typingctx, dst, i, a, p, b, w, scale):
    """dst[i, :] = a[p, :] * b[w, :] * scale over the lanes (the product first)."""
    _check_lane_arrays(dst, a, b)

    def codegen(context, builder, sig, args):
        d, x, y = _lane_rows(context, builder, sig, args[:6])
        product = builder.fmul(builder.load(x, align=8), builder.load(y, align=8))
        builder.store(builder.fmul(product, _splat(builder, args[6])), d, align=8)
        return context.get_dummy_value()
    return types.void(dst, i, a, p, b, w, types.float64), codegen


@intrinsic
def _add_row(typingctx, dst, i, src, j):
    """dst[i, :] += src[j, :] over the lanes: one vector add."""
    _check_lane_arrays(dst, src)

    def codegen(context, builder, sig, args):
        d, x = _lane_rows(context, builder, sig, args)
        builder.store(builder.fadd(builder.load(d, align=8), builder.load(x, align=8)), d,
                      align=8)
        return context.get_dummy_value()
    return types.void(dst, i, src, j), codegen


@intrinsic
def _chen_level2(typingctx, sig, i, a, delta, b, seg):
    """Depth 3's level 2 for the coefficient i = (a, b) over the lanes:
    sig[i] = (sig[i] + delta[b] sig[a]) + seg[i] (``_concatenate``'s product, then the
    segment's word), the sum in a register between them."""
    _check_lane_arrays(sig, delta, seg)

    def codegen(context, builder, signature, args):
        t = signature.args
        row = [_lane_row(context, builder, t[k], args[k], t[m], args[m]) for k, m in
               ((0, 1), (0, 2), (3, 4), (5, 1))]
        s_i, s_a, d_b, g_i = (builder.load(r, align=8) for r in row)
        acc = builder.fadd(s_i, builder.fmul(d_b, s_a))
        builder.store(builder.fadd(acc, g_i), row[0], align=8)
        return context.get_dummy_value()
    return types.void(sig, i, a, delta, b, seg), codegen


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
                _scaled_product(seg, i, delta, p, seg, w, inv)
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
                    _add_product(sig, i, seg, u, sig, w)
                    i += 1
        for i in range(dst, offsets[level]):
            _add_row(sig, i, seg, i)


@intrinsic
def _chen_level3(typingctx, sig, i0, ab, a, seg, bc0, delta, d, third):
    """Depth 3's top level in one pass, for the d coefficients i0 + c = (ab, c) over the
    lanes: sig[i0 + c] = ((sig[i0 + c] + delta[c] sig[ab]) + seg[bc0 + c] sig[a])
    + (delta[c] seg[ab]) third, i.e. ``_concatenate``'s two products and the segment's own
    word (``_segment``'s level 3), each rounded as there and added in iisignature's order,
    the sum kept in a register between them instead of stored and loaded (the segment's
    word is never stored). The rows sig[ab], sig[a] and seg[ab] (levels 2 and 1, which no
    level-3 store touches) are loaded once."""
    _check_lane_arrays(sig, seg, delta)

    def codegen(context, builder, signature, args):
        t = signature.args
        s_ab, s_a = (builder.load(_lane_row(context, builder, t[0], args[0], t[k], args[k]),
                                  align=8) for k in (2, 3))
        g_ab = builder.load(_lane_row(context, builder, t[4], args[4], t[2], args[2]), align=8)
        scale = _splat(builder, args[8])
        count = context.cast(builder, args[7], t[7], types.intp)
        i0 = context.cast(builder, args[1], t[1], types.intp)
        bc0 = context.cast(builder, args[5], t[5], types.intp)
        with cgutils.for_range(builder, count) as loop:
            c = loop.index
            dst = _lane_row(context, builder, t[0], args[0], types.intp, builder.add(i0, c))
            g_bc = builder.load(_lane_row(context, builder, t[4], args[4], types.intp,
                                          builder.add(bc0, c)), align=8)
            d_c = builder.load(_lane_row(context, builder, t[6], args[6], types.intp, c),
                               align=8)
            acc = builder.fadd(builder.load(dst, align=8), builder.fmul(d_c, s_ab))
            acc = builder.fadd(acc, builder.fmul(g_bc, s_a))
            own = builder.fmul(builder.fmul(d_c, g_ab), scale)
            builder.store(builder.fadd(acc, own), dst, align=8)
        return context.get_dummy_value()
    return types.void(sig, i0, ab, a, seg, bc0, delta, d, types.float64), codegen


@numba.njit(inline="always", **JIT)
def _extend_depth3(sig, seg, delta, d, offsets):
    """sig becomes sig ⊗ (the segment delta's signature) at depth 3, as ``_segment`` then
    ``_concatenate`` compute it, every coefficient's products and sums the same and in the
    same order, in one pass per level: level 2 of the segment first (into seg, as
    ``_segment``), then each coefficient of levels 3, 2, 1 updated once (``_chen_level3``,
    ``_chen_level2``, then + delta). About twice as fast as the two (fewer loads and stores
    per coefficient); the bits are the same (tests against iisignature)."""
    o2, o3 = offsets[1], offsets[2]
    i = o2
    for a in range(d):
        for b in range(d):
            _scaled_product(seg, i, delta, b, delta, a, 0.5)
            i += 1
    for ab in range(d * d):
        _chen_level3(sig, o3 + ab * d, o2 + ab, ab // d, seg, o2 + (ab % d) * d, delta, d,
                     1.0 / 3.0)
    i = o2
    for a in range(d):
        for b in range(d):
            _chen_level2(sig, i, a, delta, b, seg)
            i += 1
    for i in range(d):
        _add_row(sig, i, delta, i)


@numba.njit(parallel=True, **JIT)
def signature_batch(paths, lengths, n_points, depth, time, basepoint, dt, offsets, order,
                    ends, out):
    """Signatures of paths (B, N, S) float64 with lengths (B,), as iisignature computes them
    over their first ``n_points`` points, into out (B, offsets[depth]) float64; the
    channels are the time's (its index in TIMES) plus the S states.

    Each thread takes LANES paths at a time, in ``order`` (longest ``ends`` first, so that
    a chunk's lanes end together), every lane doing iisignature's scalar arithmetic for its
    own path. A chunk stops one segment after its last moving end: past a path's end every
    segment is zero, and a zero segment leaves a finite signature as it is (bar a -0.0
    coefficient, which the first one turns into +0.0), so iisignature's remaining ones
    would change no bit; if a coefficient is not finite the chunk goes on to n_points."""
    d = paths.shape[2] + (0 if time == 2 else 1)
    n = offsets[depth]
    n_paths = paths.shape[0]
    for chunk in numba.prange((n_paths + LANES - 1) // LANES):
        lane_paths = np.empty(LANES, dtype=np.int64)
        last = 0
        for lane in range(LANES):  # lanes past the batch repeat its last path
            lane_paths[lane] = order[min(chunk * LANES + lane, n_paths - 1)]
            last = max(last, ends[lane_paths[lane]])
        stop = min(last + 1, n_points - 1)
        prev = np.empty((d, LANES))
        point = np.empty((d, LANES))
        delta = np.empty((d, LANES))
        seg = np.empty((n, LANES))
        sig = np.zeros((n, LANES))
        _point(paths, lane_paths, 0, lengths, time, basepoint, dt, prev)
        k = 1
        while k < n_points:
            _point(paths, lane_paths, k, lengths, time, basepoint, dt, point)
            for i in range(d):
                for lane in range(LANES):
                    delta[i, lane] = point[i, lane] - prev[i, lane]
                    prev[i, lane] = point[i, lane]
            if k == 1:  # iisignature swaps the first segment's signature in
                _segment(delta, d, depth, offsets, sig)
            elif depth == 3:
                _extend_depth3(sig, seg, delta, d, offsets)
            else:
                _segment(delta, d, depth, offsets, seg)
                _concatenate(sig, seg, depth, offsets)
            if k == stop and not np.isfinite(sig).all():
                stop = n_points - 1
            if k >= stop:
                break
            k += 1
        for lane in range(min(LANES, n_paths - chunk * LANES)):
            for i in range(n):
                out[lane_paths[lane], i] = sig[i, lane]


def signatures(paths, lengths, n_points: int, depth: int, time: int, basepoint: bool,
               dt: float, offsets) -> np.ndarray:
    """``signature_batch`` of paths (B, N, S) float64 C-contiguous and lengths (B,) int64
    -> (B, offsets[depth]); chunks go to the threads one at a time (their costs differ)."""
    out = np.empty((paths.shape[0], int(offsets[-1])))
    if paths.shape[0] == 0:
        return out
    ends = moving_ends(paths, paths.view(np.int64), lengths, n_points)
    order = np.argsort(-ends, kind="stable").astype(np.int64)
    chunksize = numba.get_parallel_chunksize()
    numba.set_parallel_chunksize(1)
    try:
        signature_batch(paths, lengths, n_points, depth, time, basepoint, dt, offsets, order,
                        ends, out)
    finally:
        numba.set_parallel_chunksize(chunksize)
    return out


def level_offsets(channels: int, depth: int) -> np.ndarray:
    """Where each level starts in the flat signature: (depth + 1,) int64, the last entry
    the signature's length sum(channels**k, k = 1..depth)."""
    sizes = [channels ** k for k in range(1, depth + 1)]
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
