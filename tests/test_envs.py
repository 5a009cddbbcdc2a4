import gymnasium
import numpy as np
import pytest

from cpgbench.envs import SUPPORTED_ENVS, joint_limits, make_env, robot_spec
from cpgbench.errors import CpgbenchError


def test_unknown_env_and_bad_settings():
    with pytest.raises(CpgbenchError, match="supported envs: AntBulletEnv-v0, HalfCheetahBulletEnv-v0"):
        make_env("Nope")
    with pytest.raises(CpgbenchError, match="position_gain"):
        make_env("AntBulletEnv-v0", control="position", position_gain=-1.0)
    with pytest.raises(CpgbenchError, match="torque_scale"):
        make_env("AntBulletEnv-v0", torque_scale=0.0)
    for bad in (-0.1, 4.0, float("nan")):
        with pytest.raises(CpgbenchError, match="target_angle"):
            make_env("AntBulletEnv-v0", target_angle=bad)


@pytest.mark.sim
@pytest.mark.parametrize("env_id", SUPPORTED_ENVS)
def test_fast_step_matches_stock_over_full_episodes(env_id):
    """Same seed, same actions: the fast step gives the stock observation, reward and termination."""
    fast, stock = make_env(env_id), make_env(env_id, fast=False)
    ref = gymnasium.make(env_id)  # the untouched stock env, through gymnasium itself
    rng = np.random.default_rng(1)
    for seed in (0, 1):
        o1, _ = fast.reset(seed=seed)
        o2, _ = stock.reset(seed=seed)
        o3, _ = ref.reset(seed=seed)
        assert np.array_equal(o1, o3) and np.array_equal(o2, o3)
        for _ in range(1000):
            a = rng.uniform(-1.2, 1.2, fast.action_space.shape).astype(np.float32)
            s1, s2, s3 = fast.step(a), stock.step(a), ref.step(a)
            np.testing.assert_allclose(s1[0], s3[0], rtol=1e-6, atol=1e-6)
            assert s1[1] == pytest.approx(s3[1], abs=1e-5)
            assert s1[2:4] == s3[2:4]
            for k in ("alive", "progress", "electricity", "joints_at_limit", "contacts", "torque", "x", "y", "yaw"):
                np.testing.assert_allclose(s1[4][k], s2[4][k], rtol=1e-6, atol=1e-6)
            terms = ("alive", "progress", "electricity", "joints_at_limit")
            assert sum(s1[4][k] for k in terms) == pytest.approx(s1[1])
            if s1[2] or s1[3]:
                break


@pytest.mark.sim
def test_target_angle_moves_the_target_and_everything_that_reads_it():
    """The drawn target direction reaches the reset observation, the stock robot's own state and the progress
    term: the fast step and the stock step (which reads the robot's target) agree step by step."""
    fast, stock = make_env("AntBulletEnv-v0", target_angle=1.0), make_env("AntBulletEnv-v0", fast=False,
                                                                         target_angle=1.0)
    rng = np.random.default_rng(2)
    angles = []
    for seed in (0, 1, 2):
        o1, _ = fast.reset(seed=seed)
        o2, _ = stock.reset(seed=seed)
        np.testing.assert_array_equal(o1, o2)
        st = fast.unwrapped.stock
        np.testing.assert_allclose(st.robot.calc_state()[1:3], o1[1:3], atol=1e-6)  # the robot's own reading
        theta = np.arctan2(st.walk_target_y, st.walk_target_x)
        assert abs(theta) <= 1.0 and np.hypot(st.walk_target_x, st.walk_target_y) == pytest.approx(1e3)
        angles.append(np.arctan2(o1[1], o1[2]))
        for _ in range(200):
            a = rng.uniform(-1, 1, 8).astype(np.float32)
            s1, s2 = fast.step(a), stock.step(a)
            np.testing.assert_allclose(s1[0], s2[0], rtol=1e-6, atol=1e-6)
            assert s1[4]["progress"] == pytest.approx(s2[4]["progress"], abs=1e-4)
            if s1[2]:
                break
    assert len({round(float(x), 3) for x in angles}) == 3  # a fresh direction at each reset
    o, _ = make_env("AntBulletEnv-v0").reset(seed=0)
    assert abs(np.arctan2(o[1], o[2])) < 1e-3  # the default: the stock target straight ahead


@pytest.mark.sim
def test_info_contacts_are_this_steps_and_torques_are_applied():
    env = make_env("AntBulletEnv-v0")
    obs, _ = env.reset(seed=0)
    prev = None
    for _ in range(60):
        obs, _, _, _, info = env.step(np.ones(8, dtype=np.float32))
        if prev is not None:  # the observation's last 4 entries are the previous step's contacts
            assert np.array_equal(obs[-4:], prev)
        prev = info["contacts"]
        spec = robot_spec("AntBulletEnv-v0")
        np.testing.assert_allclose(info["torque"], spec.max_torque)  # torque control: applied = commanded


def test_a_robot_spec_off_the_stock_layout_is_refused():
    import dataclasses

    spec = robot_spec("HalfCheetahBulletEnv-v0")
    assert (spec.joint_slice, spec.contact_slice) == (slice(8, 20), slice(20, 26))
    with pytest.raises(ValueError, match="obs_dim 27"):
        dataclasses.replace(spec, obs_dim=27)


@pytest.mark.sim
@pytest.mark.parametrize("env_id", SUPPORTED_ENVS)
def test_observation_layout_is_the_simulators(env_id):
    """RobotSpec's slices read the stock observation: the joints' positions normalized between the limits and
    their velocities as the simulator has them after the step, the feet's contacts of the step before."""
    spec, (lo, hi) = robot_spec(env_id), joint_limits(env_id)
    env = make_env(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(3)
    prev = None
    for _ in range(50):
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, spec.action_dim).astype(np.float32))
        q = 2.0 * (info["joint_pos"] - 0.5 * (lo + hi)) / (hi - lo)
        np.testing.assert_allclose(obs[spec.joint_position_slice], np.clip(q, -5, 5), atol=1e-5)
        np.testing.assert_allclose(obs[spec.joint_slice][1::2], np.clip(0.1 * info["joint_vel"], -5, 5), atol=1e-5)
        if prev is not None:
            assert np.array_equal(obs[spec.contact_slice], prev)
        prev = info["contacts"]
    assert spec.contact_slice.stop == len(obs) == spec.obs_dim


@pytest.mark.sim
def test_position_control_tracks_targets_with_explicit_force():
    env = make_env("AntBulletEnv-v0", control="position", position_gain=0.5)
    env.reset(seed=0)
    target = np.array([0.2, 1.0, -0.2, -1.0, 0.2, -1.0, -0.2, 1.0])
    for _ in range(100):
        _, _, _, _, info = env.step(target)
    np.testing.assert_allclose(info["joint_pos"], target, atol=0.1)
    assert np.all(np.abs(info["torque"]) <= np.array(robot_spec("AntBulletEnv-v0").max_torque) + 1e-6)


@pytest.mark.sim
def test_ant_leg_layout_from_geometry():
    """Legs 1 and 4 are the front ones (+x = walk target); the trot diagonals are (1, 3) and (2, 4)."""
    env = make_env("AntBulletEnv-v0")
    env.reset(seed=0)
    r = env.unwrapped.stock.robot
    xy = [r.parts[f].current_position()[:2] for f in r.foot_list]
    front = [k + 1 for k, (x, _) in enumerate(xy) if x > 0]
    left = [k + 1 for k, (_, y) in enumerate(xy) if y > 0]
    assert front == [1, 4] and left == [1, 2]


def test_nonfinite_action_is_a_clear_error():
    env = make_env("AntBulletEnv-v0")
    env.reset(seed=0)
    with pytest.raises(CpgbenchError, match="non-finite"):
        env.step(np.full(8, np.nan))


@pytest.mark.parametrize("env_id", SUPPORTED_ENVS)
def test_action_space_is_torque_box_or_joint_limits_in_radians(env_id):
    n = robot_spec(env_id).action_dim
    torque = make_env(env_id).action_space
    assert torque == gymnasium.spaces.Box(-1.0, 1.0, (n,), np.float32)
    pos = make_env(env_id, control="position").action_space
    lower, upper = joint_limits(env_id)
    assert pos.dtype == np.float32 and pos.shape == (n,)
    # exactly the limits (they are float32 numbers): ClipAction clips to the very bounds the env clips to
    assert np.array_equal(pos.low.astype(np.float64), lower) and np.array_equal(pos.high.astype(np.float64), upper)
    assert np.all(lower < upper)
    if env_id == "AntBulletEnv-v0":
        np.testing.assert_allclose(lower[1::2], [0.5236, -1.7453, -1.7453, 0.5236], atol=1e-4)
        np.testing.assert_allclose(upper[1::2], [1.7453, -0.5236, -0.5236, 1.7453], atol=1e-4)
    else:
        np.testing.assert_allclose([lower[-1], upper[-1]], [-3.1, -0.3], atol=1e-6)


@pytest.mark.sim
@pytest.mark.parametrize("env_id", SUPPORTED_ENVS)
def test_position_mode_limits_are_the_simulated_ones_and_targets_beyond_them_are_clipped(env_id):
    a, b = make_env(env_id, control="position"), make_env(env_id, control="position")
    a.reset(seed=3)
    b.reset(seed=3)
    u = a.unwrapped
    np.testing.assert_array_equal(u.joint_lower, a.action_space.low.astype(np.float64))
    np.testing.assert_array_equal(u.joint_upper, a.action_space.high.astype(np.float64))
    rng = np.random.default_rng(0)
    span = u.joint_upper - u.joint_lower
    for _ in range(50):
        wild = rng.uniform(u.joint_lower - span, u.joint_upper + span)  # most of it outside the limits
        sa, sb = a.step(wild), b.step(np.clip(wild, a.action_space.low, a.action_space.high))
        np.testing.assert_array_equal(sa[0], sb[0])
        assert sa[1] == sb[1]


def test_a_fixed_torque_limit_clips_a_stronger_actuator_and_leaves_a_weaker_one():
    import numpy as np

    from cpgbench.envs import make_env

    a = np.array([0.2, -0.9, 0.5, 1.0, -0.3, 0.7, -1.0, 0.05])
    torques = {}
    for scale, limit in ((1.0, None), (3.0, None), (3.0, 1.0), (0.5, 1.0)):
        env = make_env("AntBulletEnv-v0", torque_scale=scale, torque_limit=limit)
        env.reset(seed=0)
        torques[(scale, limit)] = env.step(a)[4]["torque"]
        mx = env.unwrapped.max_torque
        env.close()
    np.testing.assert_allclose(torques[(3.0, None)], 3 * torques[(1.0, None)])  # stronger, the limit with it
    np.testing.assert_allclose(torques[(3.0, 1.0)], np.clip(3 * mx * a, -mx, mx))  # stronger, the stock limit
    np.testing.assert_allclose(torques[(0.5, 1.0)], 0.5 * torques[(1.0, None)])  # weaker: the limit never binds
