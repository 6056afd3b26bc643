"""The environments, by gymnasium id: each an ``envs.base.Environment`` built by its own
module (``envs/cartpole.py``, ``mountain_car.py``, ``acrobot.py``, ``pendulum.py``).
Adding one is one module plus its oracle tests, and a line here."""

from __future__ import annotations

from sigqd_utils.envs.acrobot import ACROBOT
from sigqd_utils.envs.base import Environment
from sigqd_utils.envs.cartpole import CARTPOLE
from sigqd_utils.envs.mountain_car import MOUNTAIN_CAR
from sigqd_utils.envs.pendulum import PENDULUM

ENVIRONMENTS = {env.id: env for env in (CARTPOLE, MOUNTAIN_CAR, ACROBOT, PENDULUM)}
DEFAULT = CARTPOLE.id


def environment(env: str | Environment | None = None) -> Environment:
    """The Environment named ``env``, or one error listing those there are.

    Args:
        env: a gymnasium id (``ENVIRONMENTS``' keys), an Environment (returned as it is), or
            None for CartPole-v1.

    Returns:
        The Environment: its engine kernel, axes, bounds and gymnasium set-up.
    """
    if isinstance(env, Environment):
        return env
    env = DEFAULT if env is None else env
    if not isinstance(env, str) or env not in ENVIRONMENTS:
        raise ValueError(f"unknown environment {env!r}; one of {', '.join(ENVIRONMENTS)}")
    return ENVIRONMENTS[env]
