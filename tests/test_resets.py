"""The reset states without Python in the loop (``engine.resets``): numpy's SeedSequence,
PCG64 and Generator.uniform re-implemented in numba, against numpy itself for thousands of
seeds (small, 64-bit as ``episode_seeds`` makes them, and the edges of the 32- and 64-bit
ranges); every environment's ``initial_states`` against gymnasium's ``reset`` in
test_classic_envs."""

from __future__ import annotations

import numpy as np
import pytest

from sigqd_utils.engine.resets import uniform_starts
from sigqd_utils.envs.base import episode_seeds, reset_uniform

EDGES = [0, 1, 2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**63 - 1, 2**63, 2**64 - 1]
SEEDS = np.concatenate([np.arange(2000, dtype=np.uint64), episode_seeds(7, (2000,)),
                        np.array(EDGES, dtype=np.uint64)])


def numpy_draws(seeds, low, high):
    return np.array([np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(s))))
                     .uniform(low, high) for s in seeds])


@pytest.mark.parametrize("low, high", [
    (np.full(4, -0.05), np.full(4, 0.05)),            # CartPole
    (np.array([-np.pi, -1.0]), np.array([np.pi, 1.0])),  # Pendulum
    (np.array([-0.6]), np.array([-0.4])),               # MountainCar
    (np.full(7, -3.0), np.full(7, 1e6))])
def test_draws_are_numpys_bit_for_bit(low, high):
    assert np.array_equal(uniform_starts(SEEDS, low, high), numpy_draws(SEEDS, low, high))


def test_reset_uniform_keeps_the_seeds_shape_and_refuses_bad_seeds():
    seeds = episode_seeds(1, (3, 5))
    out = reset_uniform(seeds, -0.05, 0.05)
    assert out.shape == (3, 5, 1)
    assert np.array_equal(out.reshape(-1), numpy_draws(seeds.ravel(), -0.05, 0.05))
    assert np.array_equal(reset_uniform([3, 4], -1, 1), numpy_draws([3, 4], -1, 1)[:, None])
    for bad in ([-1, 2], [0.5], ["1"]):
        with pytest.raises(ValueError, match="reset seeds must be non-negative integers"):
            reset_uniform(bad, -1, 1)
