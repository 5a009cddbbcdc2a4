"""cpgbench: hand-designed CPG controllers and learned CPG-like policies on the same robots and metrics.

Importing it registers the instrumented envs of :mod:`cpgbench.envs` with gymnasium, as
``cpgbench/AntBulletEnv-v0`` and ``cpgbench/HalfCheetahBulletEnv-v0`` (1000-step episodes)::

    env = gymnasium.make("cpgbench/AntBulletEnv-v0", control="position", position_gain=0.3, render_mode="rgb_array")

``gymnasium.make``'s keyword arguments are :class:`cpgbench.envs.LocomotionEnv`'s (``control``, ``position_gain``,
``velocity_gain``, ``torque_scale``, ``fast``, ``target_angle``, ``render_mode``).
"""

import gymnasium as _gymnasium

__version__ = "0.1.0"

# cpgbench.envs.SUPPORTED_ENVS and MAX_EPISODE_STEPS (not imported here: cpgbench.envs loads PyBullet, which
# prints a banner on import); tests/test_gym.py checks that they agree
_ENV_IDS = ("AntBulletEnv-v0", "HalfCheetahBulletEnv-v0")
_MAX_EPISODE_STEPS = 1000


def _register() -> None:
    for env_id in _ENV_IDS:
        gym_id = f"cpgbench/{env_id}"
        if gym_id not in _gymnasium.registry:
            _gymnasium.register(gym_id, entry_point="cpgbench.envs:LocomotionEnv", kwargs={"env_id": env_id},
                                max_episode_steps=_MAX_EPISODE_STEPS)


_register()
