"""Where XLA's float64 arithmetic parts from numpy's, the measurements behind peers.py's
robustness rows (run in the peers' environment: ``.venv-peers/bin/python
benchmarks/xla_bits.py``; ``XLA_FLAGS=--xla_cpu_max_isa=AVX`` for XLA without FMA).

Prints, over 100,000 random float64 inputs, the share of results equal to numpy's:
``a * b + c`` (XLA contracts it into an FMA where the CPU has one), ``a / t`` for a
scalar t at the top level of a jitted function and inside a ``while_loop`` (XLA divides
by a broadcast value as a multiplication by its reciprocal), and tanh; then whole gymnax
episodes (peers.py's, 2 agents of the robustness batch, 4,000 episodes each): how many
end with the engine's length and in the engine's final state, bit for bit.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402


def share_equal(x, y) -> float:
    return float((np.asarray(x) == np.asarray(y)).mean())


def main():
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(0, 10, (3, 100_000))
    t = 1.1  # CartPole's total mass
    rows = {
        "a * b + c": share_equal(jax.jit(lambda a, b, c: a * b + c)(a, b, c), a * b + c),
        "a / t, top level": share_equal(jax.jit(lambda a, t: a / t)(a, t), a / t),
        "a / t, inside a while_loop": share_equal(jax.jit(
            lambda a, t: jax.lax.while_loop(lambda s: s[1] < 1, lambda s: (s[0] / t, s[1] + 1),
                                            (a, 0))[0])(a, t), a / t),
        "tanh(a / 10)": share_equal(jax.jit(lambda a: jnp.tanh(a / 10))(a), np.tanh(a / 10)),
    }
    print(f"jax {jax.__version__}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    for what, share in rows.items():
        print(f"{what:32s} equal to numpy's in {share:7.2%} of 100,000 inputs")
    lengths, finals = episodes()
    print(f"gymnax episodes: {lengths:.2%} end with the engine's length, {finals:.2%} in its "
          "final state, bit for bit")


def episodes() -> tuple[float, float]:
    """Shares of peers.py's gymnax x64 episodes (its 'test' size) with the engine's length
    and final state."""
    sys.path.insert(0, str(Path(__file__).parent))
    import peers

    from sigqd_utils.core.rollout import rollout
    from sigqd_utils.engine.policy import MLP
    params, cells, init, physics, _ = peers.robustness_inputs("test")
    out = rollout(MLP(), params, physics, rollouts=peers.ROLLOUTS, seed=peers.SEED,
                  keep_paths=True)
    layers = [(jnp.asarray(w), jnp.asarray(b)) for w, b in MLP().unflatten(params)]
    run = jax.jit(peers.batched(peers.gymnax_episode(peers.jax_policy(jnp.float64),
                                                     jnp.float64, peers.HORIZON)))
    ret, final = run(layers, peers.gymnax_params(jnp.float64), jnp.asarray(cells),
                     jnp.asarray(init))
    return (float((np.asarray(ret).astype(np.int64) == out.lengths).mean()),
            float((np.asarray(final) == out.paths[..., -1, :]).all(-1).mean()))


if __name__ == "__main__":
    main()
