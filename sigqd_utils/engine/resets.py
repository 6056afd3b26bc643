"""gymnasium's reset states without Python in the loop: numpy's ``SeedSequence``, ``PCG64``
and ``Generator.uniform`` in numba, bit for bit.

``reset(seed=s)`` draws a classic-control environment's start from
``Generator(PCG64(SeedSequence(s))).uniform(low, high)``; building those three objects costs
about 10 µs of Python per seed, a third of a QD generation's overhead. ``uniform_starts``
does the same arithmetic for a whole batch of seeds in compiled code (tested against numpy
for thousands of seeds, the 64-bit ones ``envs.base.episode_seeds`` makes among them).
Hand-written: numba runs numpy's ``Generator`` methods but cannot build one from a seed.

The algorithms, from numpy's ``bit_generator.pyx`` and ``pcg64.h``: SeedSequence hashes the
seed's 32-bit words into a pool of 4 (``_mix``) and hashes the pool into the words asked for
(``_generate``); PCG64 seeds its 128-bit LCG from 4 such 64-bit words and outputs XSL-RR;
``uniform`` is ``low + (high - low) * (next64 >> 11) * 2**-53``. 32-bit arithmetic is done
in uint64 and masked (numba widens small integers), 128-bit as (high, low) uint64 pairs.
"""

from __future__ import annotations

import numba
import numpy as np

from sigqd_utils.engine.libm import JIT

_U64 = np.uint64
_M32 = _U64(0xFFFFFFFF)
_INIT_A, _MULT_A = _U64(0x43B0D7E5), _U64(0x931E8875)
_INIT_B, _MULT_B = _U64(0x8B51F9DD), _U64(0x58F38DED)
_MIX_L, _MIX_R = _U64(0xCA01F9DD), _U64(0x4973F715)
_XSHIFT = _U64(16)
_POOL = 4
_PCG_MULT_HIGH, _PCG_MULT_LOW = _U64(2549297995355413924), _U64(4865540595714422341)
_TO_DOUBLE = 1.0 / 9007199254740992.0


@numba.njit(inline="always", **JIT)
def _hashmix(value, hash_const):
    """SeedSequence's hashmix -> (value, the next hash constant), 32-bit."""
    value = (value ^ hash_const) & _M32
    hash_const = (hash_const * _MULT_A) & _M32
    value = (value * hash_const) & _M32
    return value ^ (value >> _XSHIFT), hash_const


@numba.njit(inline="always", **JIT)
def _mix_words(x, y):
    result = (_MIX_L * x - _MIX_R * y) & _M32
    return result ^ (result >> _XSHIFT)


@numba.njit(inline="always", **JIT)
def _mix(seed, pool):
    """SeedSequence(seed)'s entropy pool (4 uint32 as uint64) into ``pool``: the seed's 32-bit
    words, least significant first (one word, 0, for seed 0)."""
    words = np.zeros(2, dtype=np.uint64)
    words[0] = seed & _M32
    words[1] = seed >> _U64(32)
    n_words = 2 if words[1] else 1
    h = _INIT_A
    for i in range(_POOL):
        pool[i], h = _hashmix(words[i] if i < n_words else _U64(0), h)
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                mixed, h = _hashmix(pool[src], h)
                pool[dst] = _mix_words(pool[dst], mixed)


@numba.njit(inline="always", **JIT)
def _generate(pool, out64):
    """SeedSequence.generate_state(len(out64), np.uint64) from the pool, into out64."""
    h = _INIT_B
    for i in range(2 * out64.shape[0]):
        value = (pool[i % _POOL] ^ h) & _M32
        h = (h * _MULT_B) & _M32
        value = (value * h) & _M32
        value ^= value >> _XSHIFT
        if i % 2 == 0:
            out64[i // 2] = value
        else:
            out64[i // 2] |= value << _U64(32)


@numba.njit(inline="always", **JIT)
def _mulhi(a, b):
    """The high 64 bits of the 128-bit product a * b."""
    a_lo, a_hi, b_lo, b_hi = a & _M32, a >> _U64(32), b & _M32, b >> _U64(32)
    lo_lo, hi_lo, lo_hi = a_lo * b_lo, a_hi * b_lo, a_lo * b_hi
    cross = (lo_lo >> _U64(32)) + (hi_lo & _M32) + lo_hi
    return a_hi * b_hi + (hi_lo >> _U64(32)) + (cross >> _U64(32))


@numba.njit(inline="always", **JIT)
def _step(high, low, inc_high, inc_low):
    """One step of PCG64's LCG: state * multiplier + increment, mod 2**128."""
    new_high = _mulhi(low, _PCG_MULT_LOW) + high * _PCG_MULT_LOW + low * _PCG_MULT_HIGH
    new_low = low * _PCG_MULT_LOW
    out_low = new_low + inc_low
    return new_high + inc_high + (_U64(1) if out_low < new_low else _U64(0)), out_low


@numba.njit(inline="always", **JIT)
def _output(high, low):
    """PCG64's XSL-RR output of a state."""
    value = high ^ low
    rot = high >> _U64(58)
    return (value >> rot) | (value << ((_U64(64) - rot) & _U64(63)))


@numba.njit(**JIT)
def uniform_starts(seeds, low, high):
    """``Generator(PCG64(SeedSequence(s))).uniform(low, high)`` for every seed: seeds (n,)
    uint64, low and high (k,) float64 -> (n, k) float64, bit for bit numpy's."""
    n, k = seeds.shape[0], low.shape[0]
    out = np.empty((n, k))
    span = high - low
    pool = np.zeros(_POOL, dtype=np.uint64)
    words = np.zeros(4, dtype=np.uint64)
    for s in range(n):
        _mix(seeds[s], pool)
        _generate(pool, words)
        # pcg64_set_seed: state from words 0-1, increment from words 2-3 (high word first)
        inc_high = (words[2] << _U64(1)) | (words[3] >> _U64(63))
        inc_low = (words[3] << _U64(1)) | _U64(1)
        high_s, low_s = _step(_U64(0), _U64(0), inc_high, inc_low)
        low_sum = low_s + words[1]
        high_s = high_s + words[0] + (_U64(1) if low_sum < low_s else _U64(0))
        high_s, low_s = _step(high_s, low_sum, inc_high, inc_low)
        for j in range(k):
            high_s, low_s = _step(high_s, low_s, inc_high, inc_low)
            u = np.float64(_output(high_s, low_s) >> _U64(11)) * _TO_DOUBLE
            out[s, j] = low[j] + span[j] * u
    return out
