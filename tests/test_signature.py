"""Signatures against independent references: Chen's identity in numpy, and iisignature
(the engine's kernel must give its 64 bits in every coefficient)."""

import math

import iisignature
import numpy as np
import pytest

from sigqd_utils.core.rollout import rollout
from sigqd_utils.core.signature import augment, expected_signature, labels, sig_dim, signature
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import environment


def tensor_product(a, b, depth, d):
    """Truncated tensor-algebra product of two group-likes given as level lists (level 0 = 1)."""
    out = [np.zeros((d,) * n) for n in range(depth + 1)]
    out[0] = np.array(1.0)
    for n in range(1, depth + 1):
        for k in range(n + 1):
            out[n] = out[n] + np.multiply.outer(a[k], b[n - k])
    return out


def reference_signature(x, depth):
    """Signature of a piecewise linear path x (N, d): Chen's product of segment exponentials,
    each segment's level n being delta^(x n) / n!."""
    d = x.shape[1]
    sig = [np.array(1.0)] + [np.zeros((d,) * n) for n in range(1, depth + 1)]
    for delta in np.diff(x, axis=0):
        seg = [np.array(1.0)] + [_power(delta, n) / math.factorial(n) for n in range(1, depth + 1)]
        sig = tensor_product(sig, seg, depth, d)
    return np.concatenate([s.ravel() for s in sig[1:]])


def _power(v, n):
    out = v
    for _ in range(n - 1):
        out = np.multiply.outer(out, v)
    return out


@pytest.fixture(scope="module")
def rollouts():
    rng = np.random.default_rng(0)
    params = rng.normal(0, 0.4, (3, MLP().n_params))
    return rollout(MLP(), params, rollouts=2, seed=1, keep_paths=True)


@pytest.mark.parametrize("depth", [3, 5])
def test_matches_chen_reference(rollouts, depth):
    paths, lengths = rollouts.paths[:, 0], rollouts.lengths[:, 0]
    sig = signature(paths, lengths, depth)
    assert sig.shape == (3, 2, sig_dim(5, depth))
    for p in range(3):
        for r in range(2):
            T = lengths[p, r]
            s = paths[p, r, :T + 1]
            x = np.column_stack([np.arange(T + 1) / T, s - s[0]])  # (k/T, s_k - s_0)
            assert np.allclose(sig[p, r], reference_signature(x, depth), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("time", ["fraction", "seconds", "none"])
@pytest.mark.parametrize("basepoint", [True, False])
def test_path_variants_match_chen_reference(rollouts, time, basepoint):
    """Issue 11's descriptor variants: t = k / T, t = k * 0.02 s or no time channel; the
    states basepointed (s_k - s_0) or not."""
    paths, lengths = rollouts.paths[:, 0], rollouts.lengths[:, 0]
    sig = signature(paths, lengths, 3, time=time, basepoint=basepoint)
    for p in range(3):
        for r in range(2):
            T = lengths[p, r]
            s = paths[p, r, :T + 1]
            s = s - s[0] if basepoint else s
            t = {"fraction": np.arange(T + 1) / T, "seconds": np.arange(T + 1) * 0.02}.get(time)
            x = s if t is None else np.column_stack([t, s])
            assert sig.shape[-1] == sig_dim(x.shape[1], 3)
            assert np.allclose(sig[p, r], reference_signature(x, 3), rtol=1e-9, atol=1e-12)


def test_padding_leaves_signature_unchanged(rollouts):
    paths, lengths = rollouts.paths[:, 0], rollouts.lengths[:, 0]
    full = signature(paths, lengths, 3)
    for p in range(3):
        T = lengths[p, 0]
        trimmed = signature(paths[p, :1, :T + 1], lengths[p, :1], 3)
        assert np.allclose(full[p, 0], trimmed[0], rtol=1e-12, atol=1e-14)


def test_time_words_and_sizes(rollouts):
    sig = signature(rollouts.paths[:, 0], rollouts.lengths[:, 0], 3)
    assert np.allclose(sig[..., 0], 1) and np.allclose(sig[..., 5], 0.5)
    assert np.allclose(sig[..., 30], 1 / 6)
    assert sig_dim(5, 3) == 155 and sig_dim(5, 5) == 3905
    words = labels(3)
    assert len(words) == 155 and words[0] == "(t)" and words[-1] == "(θ̇, θ̇, θ̇)"
    exp = expected_signature(rollouts.paths[:, 0], rollouts.lengths[:, 0], 3)
    assert np.allclose(exp, sig.mean(axis=1))


@pytest.mark.parametrize("call, match", [
    (lambda p, n: signature(p, n, 0), "depth"),
    (lambda p, n: signature(p, n + 600, 3), "lengths"),
    (lambda p, n: signature(p[..., :3], n, 3), "paths"),
    (lambda p, n: signature(p, n[:, :1], 3), "lengths"),
    (lambda p, n: signature(p, n, 3, time="minutes"), "signature time must be one of"),
    (lambda p, n: signature(p, n - 0.5, 3), "whole numbers of steps"),
])
def test_bad_input(rollouts, call, match):
    with pytest.raises(ValueError, match=match):
        call(rollouts.paths[:, 0], rollouts.lengths[:, 0])


def _bits(a):
    return np.ascontiguousarray(a).view(np.uint64)


@pytest.mark.parametrize("depth", [1, 2, 3, 4])
@pytest.mark.parametrize("time", ["fraction", "seconds", "none"])
@pytest.mark.parametrize("basepoint", [True, False])
def test_kernel_is_iisignature_bit_for_bit(depth, time, basepoint):
    """The engine's signature kernel against iisignature.sig of the augmented, trimmed
    paths: the same 64 bits in every coefficient, for batches that fill the SIMD lanes
    partly (13 paths: one full chunk of 8 and one of 5), one-step episodes included."""
    rng = np.random.default_rng(depth * 10 + len(time) + basepoint)
    out = rollout(MLP(), rng.normal(0, 0.5, (13, MLP().n_params)), rollouts=2, seed=depth,
                  keep_paths=True)
    paths, lengths = out.paths[:, 0], out.lengths[:, 0].copy()
    lengths[0, 0] = 1  # a path of two points
    x = augment(paths, lengths, time, basepoint)[..., :int(lengths.max()) + 1, :]
    expected = iisignature.sig(np.ascontiguousarray(x), depth)
    np.testing.assert_array_equal(_bits(signature(paths, lengths, depth, time, basepoint)),
                                  _bits(expected))


@pytest.mark.parametrize("env", ["CartPole-v1", "Acrobot-v1", "MountainCar-v0", "Pendulum-v1"])
def test_kernel_is_iisignature_on_long_random_walks(env):
    """Rough 500-step paths with large increments (every level far from zero), in every
    environment's channels (3 to 7 with the time: the fused depth-3 levels for each width)."""
    rng = np.random.default_rng(7)
    n_state = environment(env).state_dim
    paths = np.cumsum(rng.normal(0, 0.3, (9, 501, n_state)), axis=1)
    lengths = rng.integers(1, 501, 9)
    lengths[3] = 500
    x = augment(paths, lengths, env=env)[..., :int(lengths.max()) + 1, :]
    np.testing.assert_array_equal(_bits(signature(paths, lengths, 3, env=env)),
                                  _bits(iisignature.sig(np.ascontiguousarray(x), 3)))


def test_backends(rollouts):
    """iisignature as the backend gives the kernel's bits; pysiglib (not a project pin) is
    within 1e-12 where installed, one clear error where not; an unknown backend is one
    error too."""
    paths, lengths = rollouts.paths[:, 0], rollouts.lengths[:, 0]
    ours = signature(paths, lengths, 3)
    np.testing.assert_array_equal(_bits(signature(paths, lengths, 3, backend="iisignature")),
                                  _bits(ours))
    try:
        import pysiglib  # noqa: F401
    except ImportError:
        with pytest.raises(ValueError, match=r"pip install pysiglib==4\.0\.0"):
            signature(paths, lengths, 3, backend="pysiglib")
    else:
        np.testing.assert_allclose(signature(paths, lengths, 3, backend="pysiglib"), ours,
                                   rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="signature backend"):
        signature(paths, lengths, 3, backend="esig")


def test_kernel_early_stop_keeps_every_bit():
    """Padded paths whose signatures hold exact zeros of both signs (a channel that never
    moves, one that only falls), and a path whose constant tail is infinite (no early stop):
    iisignature's bits, or its NaNs, wherever they are."""
    rng = np.random.default_rng(11)
    n, lengths = 60, np.array([3, 7, 20, 59, 1, 30, 12, 45, 8, 2, 33])
    paths = np.zeros((len(lengths), n, 4))
    for b, T in enumerate(lengths):
        paths[b, :T + 1, 1] = -np.cumsum(rng.random(T + 1))  # only falls
        paths[b, :T + 1, 2] = rng.normal(size=T + 1)
        paths[b, T + 1:] = paths[b, T]  # rollout's padding
    paths[4, 2:, 3] = np.inf  # a constant tail that is not finite
    for time in ("fraction", "none"):
        x = augment(paths, lengths, time)[..., :int(lengths.max()) + 1, :]
        with np.errstate(invalid="ignore"):
            expected = iisignature.sig(np.ascontiguousarray(x), 3)
            ours = signature(paths, lengths, 3, time)
        assert np.isnan(ours[4]).any()
        finite = ~np.isnan(expected)
        np.testing.assert_array_equal(np.isnan(ours), ~finite)
        np.testing.assert_array_equal(_bits(ours[finite]), _bits(expected[finite]))
        assert (_bits(expected) == _bits(np.array([-0.0]))).any() or time == "none"
