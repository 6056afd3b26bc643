"""The signature transform of rollouts (paper, section 3), bit for bit as iisignature.

A rollout s_0..s_T becomes the time-augmented, basepointed path
X_k = (k / T, s_k - s_0), k = 0..T (in R^5 for CartPole's 4-d state; the channels are
the environment's path channels after t, ``channel_labels``: CartPole's state, the other
environments' observation scaled into [-1, 1], ``Environment.path``); its truncated
signature holds the levels 1..depth concatenated (no leading 1), sig_dim(5, depth) coefficients in
iisignature's order (level by level, words in lexicographic order). Paths
padded with their last point, as ``rollout`` returns them, have the same
signature: a constant segment contributes nothing. ``signature`` computes them with
``engine.signature_kernel`` (iisignature's arithmetic, paths in parallel, the
augmentation on the way); the tests hold it to ``iisignature.sig`` of ``augment``.
"""

from __future__ import annotations

import itertools

import iisignature
import numpy as np

from sigqd_utils.engine.signature_kernel import TIMES, level_offsets, signatures
from sigqd_utils.envs import Environment, environment
from sigqd_utils.plumbing.checks import check_choice, check_int

# TIMES: the path's time channel, t = k / T (the paper's), t = k * dt in seconds (dt = 0.02 s
# for CartPole) or none (engine.signature_kernel, whose kernel takes a time by its index)
# who computes the signatures: this engine's kernel (iisignature's arithmetic, bit for bit,
# in parallel: the default), iisignature itself (one path after another), or pysiglib 4
# (faster, Horner's scheme: equal to iisignature within 1e-14, not in every bit, so the
# archives it builds differ; ``pip install pysiglib==4.0.0``; benchmarks/peers.py)
BACKENDS = ("sigqd", "iisignature", "pysiglib")


def channel_labels(env: str | Environment | None = None, time: str = "fraction") -> tuple:
    """The path's channels: "t" (unless ``time`` is "none"), then the environment's path
    channels (CartPole's: its state)."""
    check_choice("signature time", time, TIMES)
    return (("t",) if time != "none" else ()) + environment(env).path_channels


CHANNELS = channel_labels()  # CartPole's: t, x, ẋ, θ, θ̇


def sig_dim(channels: int, depth: int) -> int:
    """Number of coefficients of levels 1..depth: sum of channels**k."""
    return int(level_offsets(int(channels), check_depth(depth))[-1])


def check_depth(depth) -> int:
    return check_int("signature depth", depth)


def channels(time: str = "fraction", env: str | Environment | None = None) -> int:
    """Channels of the path: the state's size, plus one with a time channel (CartPole: 5)."""
    return len(channel_labels(env, time))


def check_paths(paths, lengths, env: Environment) -> tuple[np.ndarray, np.ndarray]:
    """Rollouts' states (..., N, S) and their steps (...) as float64 and integer arrays, or
    one error naming what is wrong."""
    paths = np.asarray(paths, dtype=np.float64)
    lengths = np.asarray(lengths)
    if paths.ndim < 2 or paths.shape[-1] != env.state_dim:
        raise ValueError(f"paths must have shape (..., n_points, {env.state_dim}) for "
                         f"{env.id}, got {paths.shape}")
    if lengths.shape != paths.shape[:-2]:
        raise ValueError(f"lengths must have shape {paths.shape[:-2]} (one per path), "
                         f"got {lengths.shape}")
    if lengths.size and not np.array_equal(lengths, np.round(lengths)):
        raise ValueError("lengths must be whole numbers of steps, got "
                         f"{lengths[lengths != np.round(lengths)].ravel()[0]!r}")
    if lengths.size and (lengths.min() < 1 or lengths.max() > paths.shape[-2] - 1):
        raise ValueError(f"lengths must lie in [1, {paths.shape[-2] - 1}] for paths of "
                         f"{paths.shape[-2]} points, got [{lengths.min()}, {lengths.max()}]")
    return paths, lengths.astype(np.int64)


def augment(paths, lengths, time: str = "fraction", basepoint: bool = True,
            env: str | Environment | None = None) -> np.ndarray:
    """(..., N, S) states, (...) steps T -> (..., N, C + 1) path (min(k/T, 1), p_k - p_0)
    of the environment's path channels p_k (``Environment.path``; CartPole's: s_k).

    ``time="seconds"``: the first channel is min(k, T) * dt (the environment's step);
    ``"none"``: no time channel, (..., N, S). ``basepoint=False``: s_k itself instead of
    s_k - s_0."""
    check_choice("signature time", time, TIMES)
    env = environment(env)
    paths, lengths = check_paths(paths, lengths, env)
    paths = env.path_of(paths)
    states = paths - paths[..., :1, :] if basepoint else paths
    if time == "none":
        return states
    k = np.arange(paths.shape[-2], dtype=np.float64)
    ends = lengths[..., None].astype(np.float64)
    t = np.minimum(k / ends, 1.0) if time == "fraction" else np.minimum(k, ends) * env.dt
    return np.concatenate([t[..., None], states], axis=-1)


def signature(paths, lengths, depth: int = 3, time: str = "fraction",
              basepoint: bool = True, env: str | Environment | None = None,
              backend: str = "sigqd") -> np.ndarray:
    """Truncated signatures of rollouts' paths (levels 1..depth, iisignature's order).

    Points past the longest episode are dropped first (they are padding), so
    a batch of short episodes costs less.

    Args:
        paths: float64 states (..., N, S), padded with each episode's last state.
        lengths: steps per episode (...), int; the path of one has lengths + 1 points.
        depth: the truncation level (3: 155 coefficients on CartPole).
        time: the time channel ``augment`` adds (the paper's "fraction": t = k / T).
        basepoint: subtract the first state (s_k - s_0), as the paper does.
        env: the environment whose states the paths hold (None: CartPole-v1).
        backend: one of BACKENDS ("sigqd": the exact kernel, bit for bit iisignature).

    Returns:
        (..., sig_dim(channels(time), depth)) float64 signatures.
    """
    depth = check_depth(depth)
    check_choice("signature time", time, TIMES)
    check_choice("signature backend", backend, BACKENDS)
    env = environment(env)
    paths, lengths = check_paths(paths, lengths, env)
    flat = paths.reshape(-1, *paths.shape[-2:])
    n_points = int(lengths.max()) + 1 if lengths.size else 0
    if backend == "sigqd":
        flat = np.ascontiguousarray(env.path_of(flat))
        out = signatures(flat, lengths.reshape(-1), n_points, depth, TIMES.index(time),
                         basepoint, float(env.dt), level_offsets(channels(time, env), depth))
    else:
        x = augment(flat, lengths.reshape(-1), time, basepoint, env)
        x = np.ascontiguousarray(x[:, :max(n_points, 1)])
        out = iisignature.sig(x, depth) if backend == "iisignature" else _pysiglib(x, depth)
    return out.reshape(*paths.shape[:-2], out.shape[-1])


def _pysiglib(x, depth: int) -> np.ndarray:
    try:
        import pysiglib
    except ImportError:
        raise ValueError("the pysiglib signature backend needs pysiglib: "
                         "pip install pysiglib==4.0.0") from None
    import numba
    return np.asarray(pysiglib.sig(x, depth, n_jobs=numba.get_num_threads()), dtype=np.float64)


def expected_signature(paths, lengths, depth: int = 3, axis: int = -1) -> np.ndarray:
    """Mean signature over the rollouts axis of ``lengths`` (the paper's descriptor).

    Args:
        paths: float64 states (..., R, N, S), padded with each episode's last state.
        lengths: steps per episode (..., R), int.
        depth: the truncation level.
        axis: the rollouts axis of ``lengths`` (default the last).

    Returns:
        (..., sig_dim) float64: ``signature`` of every rollout, averaged over rollouts.
    """
    return signature(paths, lengths, depth).mean(axis=axis if axis >= 0 else axis - 1)


def labels(depth: int, channels=CHANNELS) -> list[str]:
    """Words of the coefficients in signature order, e.g. '(ẋ, θ, θ)'."""
    check_depth(depth)
    return ["(" + ", ".join(w) + ")" for n in range(1, depth + 1)
            for w in itertools.product(channels, repeat=n)]


def level_slices(depth: int, channels: int = len(CHANNELS)) -> list[slice]:
    """slice of each level 1..depth in the flat signature."""
    offsets = level_offsets(channels, check_depth(depth))
    return [slice(int(a), int(b)) for a, b in zip(offsets[:-1], offsets[1:])]


def time_words(depth: int, channels: int = len(CHANNELS)) -> list[int]:
    """Indices of the words made of the time channel alone (t, tt, ttt, ...), one per level:
    for a path with t = k / T from 0 to 1 they equal 1/n!, the same for every agent."""
    return [sl.start for sl in level_slices(depth, channels)]
