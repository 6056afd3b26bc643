"""Where the time of one CartPole step goes: nanoseconds per step, one core.

    python benchmarks/step_costs.py [--steps 20000000]

Each part of a step runs alone in a numba loop of its own, with its result fed
back into the next iteration so that nothing is hoisted out of the loop:

- the 4-16-16-2 forward pass (policy.forward_16x16: two dense layers + 32 tanh)
- its 32 tanh alone (policy.fast_tanh), and the forward pass with ReLU (no tanh)
- the Euler update (cartpole.euler) without and with its libm sin/cos
- libm sin + cos alone
- the float64 -> float32 -> float64 round trip of the observation

and the whole step as the engine runs it (robustness batch, terminate and
fixed horizon). Then what episodes side by side in vector lanes would give (issue 40): the
forward pass of 8 agents at once, each of 8 float64 lanes its agent's scalar arithmetic in
the same order (one vector multiply and add per weight, accumulators in registers:
``dense_lanes``, LLVM IR written here, as numba leaves the SLP vectoriser off), checked bit for
bit against ``forward_16x16``, and its 32 tanh alone. The bound is what a step would cost if
only the scalar libm sin and cos remained. Last, Acrobot's and Pendulum's physics alone
(``acrobot.step``: RK4 with 19 libm cos/sin; ``pendulum.observe`` + ``step``), one episode at
a time and four interleaved in one loop: equal costs per step say the physics is bound by
throughput (its libm calls), not by the latency of one episode's chain, so episodes side by
side would not make it cheaper.
"""

from __future__ import annotations

import argparse
import math
import time

import numba
import numpy as np
from engine import engine
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from sigqd_utils.engine.policy import MLP, fast_tanh, forward_16x16
from sigqd_utils.engine.signature_kernel import LANES, _lane_row
from sigqd_utils.envs import acrobot, cartpole, pendulum
from sigqd_utils.evaluation.robustness import Grid


@numba.njit(fastmath=False, error_model="numpy")
def forward_loop(agent, relu, n):
    obs = np.array([0.01, -0.02, 0.03, 0.01])
    a, b = np.empty(16), np.empty(16)
    acc = 0.0
    for _ in range(n):
        y = forward_16x16(agent, relu, obs, a, b)
        obs[0] = y[0] * 1e-3  # feed back: no iteration can be skipped
        acc += y[1]
    return acc


@numba.njit(fastmath=False, error_model="numpy")
def tanh_loop(n):
    h = np.linspace(-2.0, 2.0, 32)
    acc = 0.0
    for _ in range(n):
        for j in range(32):
            h[j] = fast_tanh(h[j]) * 1.5
        acc += h[0]
    return acc


@numba.njit(fastmath=False, error_model="numpy")
def dynamics_loop(trig, n):
    x, x_dot, theta, theta_dot = 0.01, 0.0, 0.02, 0.0
    acc = 0
    for t in range(n):
        if trig:
            c, s = math.cos(theta), math.sin(theta)
        else:  # a cheap stand-in for libm's cos/sin
            c, s = 1.0 - 0.5 * theta * theta, theta
        x, x_dot, theta, theta_dot = cartpole.euler(x, x_dot, theta, theta_dot, c, s, t & 1,
                                                    9.8, 0.5, 0.05)
        out = cartpole.out_of_bounds(x, theta)
        if out or abs(theta_dot) > 1.0:
            x, x_dot, theta, theta_dot = 0.01, 0.0, 0.02, 0.0
        acc += out
    return acc


@numba.njit(fastmath=False, error_model="numpy")
def trig_loop(n):
    x, acc = 0.01, 0.0
    for _ in range(n):
        s, c = math.sin(x), math.cos(x)
        x = 0.2 * s + 1e-3 * c
        acc += c
    return acc


@numba.njit(fastmath=False, error_model="numpy")
def float32_loop(n):
    state = np.array([0.01, -0.02, 0.03, 0.01])
    obs = np.empty(4)
    acc = 0.0
    for _ in range(n):
        for i in range(4):
            obs[i] = np.float64(np.float32(state[i]))
        state[0] = obs[0] * 1.0000001
        acc += obs[1]
    return acc


@numba.njit(fastmath=False, error_model="numpy")
def acrobot_loop(chains, n):
    """Acrobot's step on ``chains`` episodes interleaved (default cell, cycling actions),
    each restarted at termination or every 500 steps; n // chains steps each."""
    cell = np.array([acrobot.LINK_LENGTH, acrobot.LINK_LENGTH, acrobot.LINK_COM_POS,
                     acrobot.LINK_COM_POS, acrobot.LINK_MASS, acrobot.LINK_MASS])
    state = np.zeros((chains, acrobot.WORK_DIM))
    ended = 0
    for t in range(n // chains):
        for c in range(chains):
            if acrobot.step(state[c], (t + c) % 3, cell) or t % 500 == 0:
                state[c, :acrobot.STATE_DIM] = 0.01 * (c + 1)
                state[c, acrobot.STEPPED] = 0.0
                ended += 1
    return ended


@numba.njit(fastmath=False, error_model="numpy")
def pendulum_loop(chains, n):
    """Pendulum's observe + step on ``chains`` episodes interleaved (default cell, a torque
    from the observation); n // chains steps each."""
    cell = np.array([pendulum.GRAVITY, pendulum.MASS, pendulum.LENGTH])
    state = np.zeros((chains, pendulum.WORK_DIM))
    obs = np.zeros(pendulum.OBS_DIM)
    cost = 0.0
    for _ in range(n // chains):
        for c in range(chains):
            pendulum.observe(state[c], obs)
            pendulum.step(state[c], np.float32(obs[1]), cell)
            cost += state[c, pendulum.COST]
    return cost




@intrinsic(prefer_literal=True)
def dense_lanes(typingctx, w, off, n_in, n_out, inp, out):
    """out[j, :] = w[b + j, :] + sum over i in order of inp[i, :] * w[off + i n_out + j, :]
    (b = off + n_in n_out) for the (rows, LANES) C arrays: a layer of MLP's flat layout, its
    weights lane-major (one agent per lane), n_out a literal (its sums unrolled in registers);
    the next layer's offset, b + n_out, as ``policy._dense``."""
    if not isinstance(n_out, types.IntegerLiteral):
        return None
    width = n_out.literal_value

    def codegen(context, builder, sig, args):
        vector = ir.VectorType(ir.DoubleType(), LANES)

        def row(k, index):  # row ``index`` (intp) of argument k as one <LANES x double>
            return _lane_row(context, builder, sig.args[k], args[k], types.intp, index)
        first, inputs = (context.cast(builder, args[k], sig.args[k], types.intp) for k in (1, 2))
        const = [ir.Constant(first.type, j) for j in range(width)]
        bias = builder.add(first, builder.mul(inputs, ir.Constant(first.type, width)))
        sums = [cgutils.alloca_once(builder, vector) for _ in range(width)]
        for j in range(width):
            builder.store(builder.load(row(0, builder.add(bias, const[j])), align=8), sums[j])
        with cgutils.for_range(builder, inputs) as loop:
            x = builder.load(row(4, loop.index), align=8)
            base = builder.add(first, builder.mul(loop.index, ir.Constant(first.type, width)))
            for j in range(width):
                weight = builder.load(row(0, builder.add(base, const[j])), align=8)
                builder.store(builder.fadd(builder.load(sums[j]), builder.fmul(x, weight)),
                              sums[j])
        for j in range(width):
            builder.store(builder.load(sums[j]), row(5, const[j]), align=8)  # numpy's alignment
        return builder.add(bias, ir.Constant(first.type, width))
    return types.intp(w, off, n_in, n_out, inp, out), codegen


@numba.njit(inline="always", fastmath=False, error_model="numpy")
def tanh_lanes(h, n):
    for j in range(n):
        for lane in range(LANES):
            h[j, lane] = fast_tanh(h[j, lane])


@numba.njit(fastmath=False, error_model="numpy")
def forward_lanes(weights, obs, a, b):
    """The 4-16-16-2 tanh forward pass of LANES agents: weights (386, LANES), obs (4,
    LANES) -> a[:2] (2, LANES)."""
    off = dense_lanes(weights, 0, 4, 16, obs, a)
    tanh_lanes(a, 16)
    off = dense_lanes(weights, off, 16, 16, a, b)
    tanh_lanes(b, 16)
    dense_lanes(weights, off, 16, 2, b, a)


@numba.njit(fastmath=False, error_model="numpy")
def forward_lanes_loop(weights, n):
    obs = np.empty((4, LANES))
    for i in range(4):
        obs[i, :] = (0.01, -0.02, 0.03, 0.01)[i]
    a, b = np.empty((16, LANES)), np.empty((16, LANES))
    acc = 0.0
    for _ in range(n // LANES):
        forward_lanes(weights, obs, a, b)
        for lane in range(LANES):
            obs[0, lane] = a[0, lane] * 1e-3
        acc += a[1, 0]
    return acc


@numba.njit(fastmath=False, error_model="numpy")
def tanh_lanes_loop(n):
    h = np.empty((32, LANES))
    for j in range(32):
        h[j, :] = -2.0 + 4.0 * j / 31
    acc = 0.0
    for _ in range(n // LANES):
        tanh_lanes(h, 32)
        for j in range(32):
            for lane in range(LANES):
                h[j, lane] *= 1.5
        acc += h[0, 0]
    return acc


def lanes_are_scalar(agents) -> bool:
    """Every lane of ``forward_lanes`` equals ``forward_16x16`` of its agent, bit for bit,
    on random observations."""
    rng = np.random.default_rng(1)
    weights = np.ascontiguousarray(agents.T)
    a, b = np.empty((16, LANES)), np.empty((16, LANES))
    for _ in range(100):
        obs = rng.normal(0.0, 1.0, (4, LANES))
        forward_lanes(weights, obs, a, b)
        for lane in range(LANES):
            y = forward_16x16(agents[lane], False, obs[:, lane].copy(), np.empty(16),
                              np.empty(16))
            if not np.array_equal(y[:2].view(np.int64), a[:2, lane].view(np.int64)):
                return False
    return True


def ns_per(fn, steps, *args):
    fn(*args, 1000)  # compile
    t0 = time.perf_counter()
    fn(*args, steps)
    return (time.perf_counter() - t0) / steps * 1e9


def engine_ns(episode, seconds=3.0):
    """ns per step of the engine on the robustness batch (48 agents x 400 cells x 10), 1 core."""
    mlp = MLP()
    params = np.random.default_rng(0).normal(0.0, 0.5, (48, mlp.n_params))
    return 1e9 / engine(mlp, params, Grid().physics(), 10, False, 1, seconds, episode)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000_000)
    n = ap.parse_args().steps
    numba.set_num_threads(1)
    agent = np.random.default_rng(0).normal(0.0, 0.5, MLP().n_params)
    rows = [
        ("forward pass 4-16-16-2, tanh", ns_per(forward_loop, n, agent, False)),
        ("forward pass 4-16-16-2, relu (no tanh)", ns_per(forward_loop, n, agent, True)),
        ("32 fast_tanh", ns_per(tanh_loop, n)),
        ("dynamics with libm sin/cos (cartpole.euler)", ns_per(dynamics_loop, n, True)),
        ("dynamics without sin/cos", ns_per(dynamics_loop, n, False)),
        ("libm sin + cos", ns_per(trig_loop, n)),
        ("float32 round trip of the observation", ns_per(float32_loop, n)),
    ]
    agents = np.random.default_rng(2).normal(0.0, 0.5, (LANES, MLP().n_params))
    same = "bit for bit" if lanes_are_scalar(agents) else "NOT BIT FOR BIT"
    rows += [(f"forward pass in {LANES} lanes, per agent ({same})",
              ns_per(forward_lanes_loop, n, np.ascontiguousarray(agents.T))),
             (f"32 fast_tanh in {LANES} lanes, per lane", ns_per(tanh_lanes_loop, n))]
    whole = [("whole step, engine, robustness batch, terminate", engine_ns("terminate")),
             ("whole step, engine, robustness batch, fixed horizon", engine_ns("fixed_horizon"))]
    physics = [(f"Acrobot's physics step alone (acrobot.step), {c} episode(s) interleaved",
                ns_per(acrobot_loop, n // 10, c)) for c in (1, 4)]
    physics += [(f"Pendulum's observe + step alone, {c} episode(s) interleaved",
                 ns_per(pendulum_loop, n, c)) for c in (1, 4)]
    print(f"one core, numba {numba.__version__}; ns per step")
    for name, ns in rows + whole + physics:
        print(f"{name:56s} {ns:8.1f}")
    trig = rows[5][1]
    print(f"{'bound: only the scalar libm sin + cos remain':56s} {trig:8.1f}"
          f"   ({1e3 / trig:.1f}M steps/s per core)")


if __name__ == "__main__":
    main()
