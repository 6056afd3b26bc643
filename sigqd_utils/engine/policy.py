"""The agents: fully connected MLPs 4 -> 16 -> 16 -> 2 with biases.

A population is a matrix ``params`` of shape (P, n_params), one flat vector per
agent. The flat layout is, for each layer in order, its weight matrix W of
shape (in, out) in row-major order followed by its bias b of shape (out,).
Hidden units use ``tanh`` (or ``relu``, as in ARS's MlpPolicy); the action is
the argmax of the two outputs (ties go to action 0, as ``np.argmax``).

All arithmetic is float64 on the float32 observation, in one fixed order
(bias first, then the inputs one after the other), so that the batched numpy
forward here and the numba rollout kernel compute bit-identical outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from sigqd_utils.engine.libm import JIT, pow2
from sigqd_utils.plumbing.checks import check_choice

ACTIVATIONS = ("tanh", "relu")
HIDDEN = (16, 16)  # the paper's hidden widths, every population's default

# Cephes' tanh and exp coefficients (relative error about 2e-16 in float64).
_TANH_P = (-9.64399179425052238628e-1, -9.92877231001918586564e1, -1.61468768441708447952e3)
_TANH_Q = (1.12811678491632931402e2, 2.23548839060100448583e3, 4.84406305325125486048e3)
_EXP_P = (1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1)
_EXP_Q = (3.00198505138664455042e-6, 2.52448340349684104192e-3,
          2.27265548208155028766e-1, 2.00000000000000000009e0)
_LN2_HI = 6.93145751953125e-1
_LN2_LO = 1.42860682030941723212e-6
_LOG2E = 1.4426950408889634073599


@numba.njit(inline="always", **JIT)
def fast_tanh(x):
    """tanh(x) for float64 x, branch-free so that loops over it vectorize.

    Cephes' algorithm: a rational approximation for |x| < 0.625, otherwise
    1 - 2 / (exp(2|x|) + 1) with a Cody-Waite reduced exp whose power of two
    is exact (``libm.pow2``). Agrees with libm's tanh to about 1 ulp.
    """
    a = abs(x)
    z = x * x
    small = a < 0.625
    y = min(2.0 * a, 40.0)
    k = np.floor(y * _LOG2E + 0.5)  # a float: no float -> int conversion (AVX2 has none)
    r = (y - k * _LN2_HI) - k * _LN2_LO
    rr = r * r
    px = r * ((_EXP_P[0] * rr + _EXP_P[1]) * rr + _EXP_P[2])
    qx = ((_EXP_Q[0] * rr + _EXP_Q[1]) * rr + _EXP_Q[2]) * rr + _EXP_Q[3]
    # One division serves both branches (its operands are chosen first): the small
    # branch's x z P(z) / Q(z), or the large branch's px / (qx - px) inside exp.
    num = x * z * ((_TANH_P[0] * z + _TANH_P[1]) * z + _TANH_P[2]) if small else px
    den = (((z + _TANH_Q[0]) * z + _TANH_Q[1]) * z + _TANH_Q[2]) if small else qx - px
    q = num / den
    e = 1.0 + 2.0 * q
    scale = pow2(k)  # 2**k, 0 <= k <= 58
    large = 1.0 - 2.0 / (e * scale + 1.0)
    large = large if x >= 0.0 else -large
    return x + q if small else large


@numba.njit(inline="always", **JIT)
def _dense(params, off, n_in, n_out, inp, out):
    """out[:n_out] = b + inp @ W for the layer whose W starts at params[off]; next offset."""
    bias = off + n_in * n_out
    for j in range(n_out):  # each sum in a register: bias first, then the inputs in order
        acc = params[bias + j]
        for i in range(n_in):
            acc = acc + inp[i] * params[off + i * n_out + j]
        out[j] = acc
    return bias + n_out


@numba.njit(inline="always", **JIT)
def _activate(h, n, relu):
    if relu:
        for j in range(n):
            h[j] = max(h[j], 0.0)
    else:
        for j in range(n):
            h[j] = fast_tanh(h[j])


@numba.njit(inline="always", **JIT)
def forward_into(params, sizes, relu, obs, buf_a, buf_b):
    """One agent's forward pass: params (n_params,), obs (sizes[0],) float64.

    Writes hidden units alternately into buf_a / buf_b (each >= max width) and
    returns the buffer holding the outputs (first sizes[-1] entries).
    """
    inp = obs
    off = 0
    n_layers = sizes.shape[0] - 1
    for layer in range(n_layers):
        out = buf_a if layer % 2 == 0 else buf_b
        off = _dense(params, off, sizes[layer], sizes[layer + 1], inp, out)
        if layer < n_layers - 1:
            _activate(out, sizes[layer + 1], relu)
        inp = out
    return inp


@numba.njit(inline="always", **JIT)
def forward_16x16(params, relu, obs, buf_a, buf_b, n_in=4, n_out=2):
    """forward_into for sizes (n_in, 16, 16, n_out), the widths known to the compiler
    (the environment's constants, inlined), which then unrolls and vectorises the layers
    (same arithmetic, same results)."""
    off = _dense(params, 0, n_in, 16, obs, buf_a)
    _activate(buf_a, 16, relu)
    off = _dense(params, off, 16, 16, buf_a, buf_b)
    _activate(buf_b, 16, relu)
    _dense(params, off, 16, n_out, buf_b, buf_a)
    return buf_a


@numba.njit(parallel=True, **JIT)
def _forward_batch(params, sizes, relu, obs, out):
    n_agents, batch = obs.shape[0], obs.shape[1]
    width = sizes.max()
    for k in numba.prange(n_agents * batch):
        p = k // batch
        b = k % batch
        buf_a = np.empty(width)
        buf_b = np.empty(width)
        x = np.empty(sizes[0])
        for i in range(sizes[0]):
            x[i] = np.float64(obs[p, b, i])
        y = forward_into(params[p], sizes, relu, x, buf_a, buf_b)
        for j in range(sizes[-1]):
            out[p, b, j] = y[j]


def squashed(y, low, high) -> np.ndarray:
    """SB3's squashed actor (SAC, TD3, TQC): outputs y (..., act_dim) -> the float32 action
    low + 0.5 (tanh y + 1)(high - low), as its ``predict`` computes it from the bounds."""
    low, high = (np.asarray(b, dtype=np.float32) for b in (low, high))
    scaled = np.tanh(y).astype(np.float32)
    return low + (np.float32(0.5) * (scaled + np.float32(1.0)) * (high - low))


def check_activation(activation: str) -> str:
    return check_choice("activation", activation, ACTIVATIONS)


@dataclass(frozen=True)
class MLP:
    """An MLP's shape: n_inputs -> hidden -> n_outputs; its parameters live outside, as
    (P, n_params) rows (each layer's W (in, out) row-major, then its bias).

    Args:
        hidden: the hidden widths (the paper's 16, 16).
        activation: "tanh" or "relu", every hidden layer.
        n_inputs: the observation's size (CartPole's 4).
        n_outputs: one per action (CartPole's 2), or the continuous actor's outputs.
    """

    hidden: tuple[int, ...] = HIDDEN
    activation: str = "tanh"
    n_inputs: int = 4
    n_outputs: int = 2

    def __post_init__(self):
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if any(h < 1 for h in self.hidden):
            raise ValueError(f"hidden layer sizes must be >= 1, got {self.hidden}")
        check_activation(self.activation)

    @property
    def sizes(self) -> tuple[int, ...]:
        """Layer widths, inputs to outputs: (4, 16, 16, 2)."""
        return (self.n_inputs, *self.hidden, self.n_outputs)

    @property
    def n_params(self) -> int:
        s = self.sizes
        return sum(s[i] * s[i + 1] + s[i + 1] for i in range(len(s) - 1))

    def check_params(self, params) -> np.ndarray:
        """params as a C-contiguous (P, n_params) float64 array, or ValueError."""
        params = np.asarray(params)
        if params.ndim != 2 or params.shape[1] != self.n_params or params.shape[0] < 1:
            raise ValueError(
                f"params must have shape (P, {self.n_params}) for MLP{self.sizes}, "
                f"got {params.shape}")
        if not np.issubdtype(params.dtype, np.number):
            raise ValueError(f"params must be numeric, got dtype {params.dtype}")
        params = np.ascontiguousarray(params, dtype=np.float64)
        if not np.isfinite(params).all():
            raise ValueError("params contain NaN or infinite values")
        return params

    def unflatten(self, params) -> list[tuple[np.ndarray, np.ndarray]]:
        """(P, n_params) -> [(W (P, in, out), b (P, out)) for each layer]."""
        params = self.check_params(params)
        layers, off, s = [], 0, self.sizes
        for n_in, n_out in zip(s[:-1], s[1:]):
            w = params[:, off:off + n_in * n_out].reshape(-1, n_in, n_out)
            off += n_in * n_out
            layers.append((w, params[:, off:off + n_out]))
            off += n_out
        return layers

    def flatten(self, layers) -> np.ndarray:
        """Inverse of unflatten: [(W (P, in, out), b (P, out))] -> (P, n_params)."""
        parts = []
        for w, b in layers:
            w, b = np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64)
            parts += [w.reshape(w.shape[0], -1), b.reshape(b.shape[0], -1)]
        return self.check_params(np.concatenate(parts, axis=1))

    def forward(self, params, obs) -> np.ndarray:
        """params (P, n_params), obs (P, B, 4) float32 -> outputs (P, B, 2) float64."""
        params = self.check_params(params)
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 3 or obs.shape[0] != params.shape[0] or obs.shape[2] != self.n_inputs:
            raise ValueError(
                f"obs must have shape (P={params.shape[0]}, B, {self.n_inputs}), got {obs.shape}")
        out = np.empty((obs.shape[0], obs.shape[1], self.n_outputs))
        _forward_batch(params, np.array(self.sizes, dtype=np.int64),
                       self.activation == "relu", np.ascontiguousarray(obs), out)
        return out

    def act(self, params, obs) -> np.ndarray:
        """params (P, n_params), obs (P, B, 4) float32 -> actions (P, B) int64."""
        return np.argmax(self.forward(params, obs), axis=-1)
