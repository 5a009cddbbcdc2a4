"""The envs through gymnasium: registered ids, make kwargs, check_env, rgb_array rendering."""

import warnings

import gymnasium
import numpy as np
import pybullet
import pytest
from gymnasium.utils.env_checker import check_env

import cpgbench
from cpgbench.envs import MAX_EPISODE_STEPS, SUPPORTED_ENVS, LocomotionEnv, make_env
from cpgbench.errors import CpgbenchError
from cpgbench.robots import CONTROL_DT

IDS = [f"cpgbench/{e}" for e in SUPPORTED_ENVS]


def test_import_registers_every_supported_env_with_a_1000_step_limit():
    assert cpgbench._ENV_IDS == SUPPORTED_ENVS and cpgbench._MAX_EPISODE_STEPS == MAX_EPISODE_STEPS
    for env_id in SUPPORTED_ENVS:
        spec = gymnasium.spec(f"cpgbench/{env_id}")
        assert spec.max_episode_steps == 1000 and spec.kwargs == {"env_id": env_id}
        assert spec.entry_point == "cpgbench.envs:LocomotionEnv"


def test_make_kwargs_reach_the_env():
    env = gymnasium.make("cpgbench/AntBulletEnv-v0", control="position", position_gain=0.3, velocity_gain=0.5,
                         torque_scale=0.8, target_angle=0.5)
    u = env.unwrapped
    assert isinstance(u, LocomotionEnv) and u.env_id == "AntBulletEnv-v0"
    assert (u.control, u.position_gain, u.velocity_gain, u.torque_scale, u.target_angle) == (
        "position", 0.3, 0.5, 0.8, 0.5)
    assert env.spec.max_episode_steps == 1000 and u.render_mode is None
    assert env.action_space == u.action_space and env.action_space.low[1] == pytest.approx(0.5236, abs=1e-4)
    with pytest.raises(CpgbenchError, match="control mode"):
        gymnasium.make("cpgbench/AntBulletEnv-v0", control="velocity")
    with pytest.raises(CpgbenchError, match="render_mode"):
        make_env("AntBulletEnv-v0", render_mode="human")  # only rgb_array is drawn by the env itself


def test_metadata_declares_rgb_array_at_the_control_rate():
    assert LocomotionEnv.metadata == {"render_modes": ["rgb_array"], "render_fps": round(1 / CONTROL_DT)}
    assert LocomotionEnv.metadata["render_fps"] == 61


def _check_env_warnings(env) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    return [str(w.message) for w in caught]


@pytest.mark.sim
@pytest.mark.parametrize("gym_id", IDS)
def test_check_env_passes_without_warnings(gym_id):
    """Torque control (the default): no warning at all, about the spec, the render modes or anything else."""
    env = gymnasium.make(gym_id, render_mode="rgb_array")
    try:
        assert _check_env_warnings(env) == []
    finally:
        env.close()


@pytest.mark.sim
def test_check_env_in_position_mode_warns_only_that_radians_are_not_normalized():
    """The position-mode action space is the joint limits in rad (see cpgbench.envs): gymnasium recommends a
    normalized action space, and says so; nothing about the spec or the render modes."""
    env = gymnasium.make("cpgbench/AntBulletEnv-v0", control="position", render_mode="rgb_array")
    try:
        msgs = _check_env_warnings(env)
    finally:
        env.close()
    assert len(msgs) == 1 and "symmetric and normalized space" in msgs[0], msgs
    assert not any("spec" in m or "render" in m for m in msgs)


@pytest.mark.sim
@pytest.mark.parametrize("gym_id", IDS)
def test_rgb_array_frames_come_from_a_camera_that_follows_the_torso(gym_id, monkeypatch):
    targets = []
    view = pybullet.computeViewMatrixFromYawPitchRoll

    def spy(*args, **kwargs):
        targets.append(kwargs["cameraTargetPosition"])
        return view(*args, **kwargs)

    monkeypatch.setattr(pybullet, "computeViewMatrixFromYawPitchRoll", spy)
    env = gymnasium.make(gym_id, render_mode="rgb_array")
    _, info = env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (240, 320, 3) and frame.flags.c_contiguous
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # a scene, not a blank image
    xs = [info["x"]]
    for _ in range(40):
        _, _, term, _, info = env.step(np.ones(env.action_space.shape, np.float32))
        env.render()
        xs.append(info["x"])
        if term:
            break
    env.close()
    assert len(targets) == len(xs)
    np.testing.assert_allclose([t[0] for t in targets], xs, atol=1e-9)  # the torso's x at every frame
    assert max(xs) - min(xs) > 0.01  # and it moved


@pytest.mark.sim
def test_render_without_a_mode_is_none_and_before_reset_a_clear_error():
    env = make_env("AntBulletEnv-v0")
    env.reset(seed=0)
    assert env.render() is None
    raw = LocomotionEnv("AntBulletEnv-v0", render_mode="rgb_array")
    with pytest.raises(CpgbenchError, match="reset"):
        raw.render()
