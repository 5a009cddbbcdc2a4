"""The mirror-symmetry term (learned/extensions/mirror.py): its maps against the simulator's model and physics, the
loss, its config and flag, and a short training run that logs it and resumes exactly."""

import json
import math

import numpy as np
import pybullet
import pytest
import torch
from clirun import run_script, train_split_and_resumed

from cpgbench.envs import joint_limits, make_env
from cpgbench.errors import CpgbenchError
from cpgbench.robots import ANT
from learned.checkpoint import build_agent
from learned.config import TrainConfig
from learned.extensions import Mirror, MirrorConfig, make_extensions
from learned.extensions.mirror import (
    ACTION_PERM,
    ACTION_SIGN,
    OBS_PERM,
    OBS_SIGN,
    mirror_action,
    mirror_obs,
    rotate_pairs,
    signed_permutation,
)
from learned.normalize import Normalizer
from learned.trainer import LOG_COLUMNS

ANT_ID = ANT.env_id


# ---------------------------------------------------------------------------------------------- the maps
def _is_signed_permutation(perm, sign, n):
    return sorted(perm) == list(range(n)) and all(s in (-1.0, 1.0) for s in sign) and len(sign) == n


def test_the_maps_are_signed_permutations_and_involutions():
    assert _is_signed_permutation(ACTION_PERM, ACTION_SIGN, ANT.action_dim)
    assert _is_signed_permutation(OBS_PERM, OBS_SIGN, ANT.obs_dim)
    rng = np.random.default_rng(0)
    a, o = rng.normal(size=(5, 8)), rng.normal(size=(5, 28))
    np.testing.assert_array_equal(mirror_action(mirror_action(a)), a)
    np.testing.assert_array_equal(mirror_obs(mirror_obs(o)), o)
    # as a matrix: orthogonal, symmetric (its own inverse), one +-1 per row and column
    m = mirror_action(np.eye(8))
    np.testing.assert_array_equal(m @ m, np.eye(8))
    assert set(np.abs(m).sum(0)) == set(np.abs(m).sum(1)) == {1.0} and set(np.unique(m)) <= {-1.0, 0.0, 1.0}
    # numpy keeps float32, torch keeps its dtype; any leading shape
    assert mirror_obs(o.astype(np.float32)).dtype == np.float32
    t = torch.as_tensor(o, dtype=torch.float32)
    torch.testing.assert_close(mirror_obs(t), torch.as_tensor(mirror_obs(o), dtype=torch.float32))
    assert mirror_obs(np.zeros((2, 3, 28))).shape == (2, 3, 28)


def _by_hand(o: np.ndarray) -> np.ndarray:
    """The mirror image written out by name: legs (LF, LH, RH, RF) -> (RF, RH, LH, LF), hips negated."""
    body = o[:8] * np.array([1, -1, 1, 1, -1, 1, -1, 1])  # z, sin, cos, vx, vy, vz, roll, pitch
    legs = o[8:24].reshape(4, 2, 2)[::-1].copy()  # (leg, hip/ankle, position/velocity)
    legs[:, 0, :] *= -1
    return np.concatenate([body, legs.reshape(-1), o[24:][::-1]])


def test_the_obs_map_is_the_one_written_out_by_name():
    o = np.random.default_rng(1).normal(size=28)
    np.testing.assert_array_equal(mirror_obs(o), _by_hand(o))
    assert list(ANT.joint_names) == [f"{j}_{k}" for k in range(1, 5) for j in ("hip", "ankle")]


def _rotate(q, v):
    return np.array(pybullet.multiplyTransforms([0, 0, 0], q, v, [0, 0, 0, 1])[0])


@pytest.mark.sim
def test_the_maps_follow_from_the_models_joint_axes_limits_and_feet():
    """Derived from the simulator: at zero joint angles, the mirrored joint of joint j sits at M p_j (M: y -> -y);
    a reflection turns a turn of q about n into a turn of q about -M n, so the mirrored angle is +q where the
    mirrored axis is -M n and -q where it is M n; the mirrored joint's limits are then (l, u) or (-u, -l); each
    foot hangs from its leg's ankle."""
    env = make_env(ANT_ID)
    env.reset(seed=0)
    e = env.unwrapped
    c, body = e._client, e._body
    for j in e._jidx:
        pybullet.resetJointState(body, j, 0.0, 0.0, physicsClientId=c)
    M = np.diag([1.0, -1.0, 1.0])
    base = np.array(pybullet.getBasePositionAndOrientation(body, physicsClientId=c)[0])
    pos, axis = [], []
    for j in e._jidx:
        ls = pybullet.getLinkState(body, j, physicsClientId=c)
        pos.append(np.array(ls[4]) - base)
        axis.append(_rotate(ls[5], pybullet.getJointInfo(body, j, physicsClientId=c)[13]))
    lower, upper = joint_limits(ANT_ID)
    for i in range(8):
        k = ACTION_PERM[i]
        np.testing.assert_allclose(pos[i], M @ pos[k], atol=1e-6)  # the mirrored joint is where M puts it
        if ACTION_SIGN[i] > 0:
            np.testing.assert_allclose(axis[i], -M @ axis[k], atol=1e-6)
            np.testing.assert_allclose((lower[i], upper[i]), (lower[k], upper[k]), atol=1e-6)
        else:
            np.testing.assert_allclose(axis[i], M @ axis[k], atol=1e-6)
            np.testing.assert_allclose((lower[i], upper[i]), (-upper[k], -lower[k]), atol=1e-6)
    # the normalized position maps as the angle: the mirrored ranges agree (negated: symmetric about 0)
    for i in range(8):
        if ACTION_SIGN[i] < 0:
            assert lower[i] == -upper[i]
    # foot k (the observation's contact k) hangs from ankle k: the contacts are in leg order
    ankle_of = {e._jidx[2 * leg + 1]: leg for leg in range(4)}
    for link, k in e._foot_of_link.items():
        assert ankle_of[pybullet.getJointInfo(body, link, physicsClientId=c)[16]] == k
    assert OBS_PERM[24:] == tuple(24 + ACTION_PERM[2 * k] // 2 for k in range(4))
    env.close()


# ---------------------------------------------------------------------------------------------- the physics
def _put(env, xyz, rpy, q, v, w, qd) -> None:
    e = env.unwrapped
    c = e._client
    pybullet.resetBasePositionAndOrientation(e._body, xyz, pybullet.getQuaternionFromEuler(rpy), physicsClientId=c)
    pybullet.resetBaseVelocity(e._body, v, w, physicsClientId=c)
    for j, x, xd in zip(e._jidx, q, qd):
        pybullet.resetJointState(e._body, j, float(x), float(xd), physicsClientId=c)


def _mirror_state(xyz, rpy, q, v, w, qd):
    """The mirror image of a state: y, roll, yaw and the angular velocity's x, z (a pseudovector) negate; the
    joints' angles and speeds map as the action does."""
    (x, y, z), (r, p, yaw) = xyz, rpy
    return ((x, -y, z), (-r, p, -yaw), mirror_action(np.asarray(q)), (v[0], -v[1], v[2]), (-w[0], w[1], -w[2]),
            mirror_action(np.asarray(qd)))


def _start(kind: str):
    """A state for env A and the one for env B: a mirror-symmetric state (the same for both), or a
    generic state and its mirror image."""
    rng = np.random.default_rng(1)
    if kind == "symmetric":  # base at y = 0, no roll or yaw, each leg the mirror image of its partner
        q = np.array([0.3, 1.0, -0.2, -1.1, 0.2, -1.1, -0.3, 1.0])
        qd = np.array([0.5, -0.4, 0.3, 0.2, -0.3, 0.2, -0.5, -0.4])
        a = ((0.0, 0.0, 0.75), (0.0, 0.05, 0.0), q, (0.2, 0.0, 0.0), (0.0, 0.3, 0.0), qd)
        assert np.allclose(mirror_action(q), q) and np.allclose(mirror_action(qd), qd)
        return a, a
    lo, hi = joint_limits(ANT_ID)
    a = ((0.0, 0.1, 0.8), (0.3, 0.1, 0.2), lo + (hi - lo) * rng.uniform(0.2, 0.8, 8), (0.5, 0.3, 0.0),
         (0.5, -0.4, 0.3), rng.normal(0.0, 1.0, 8))
    return a, _mirror_state(*a)


def _rollout(env, state, actions):
    """Observations and this step's foot contacts of ``actions`` from ``state`` (after one reset with seed 3)."""
    env.reset(seed=3)
    _put(env, *state)
    obs, feet = [], []
    for a in actions:
        o, *_, info = env.step(a)
        obs.append(o)
        feet.append(info["contacts"])
    return np.array(obs, dtype=float), np.array(feet)


# while the robot is in the air the two simulations are mirror images to rounding; once a foot is down, the
# contact solver (5 iterations, constraints taken in link order) splits them a little, more as the steps go on
FLIGHT_TOL = 1e-6  # before the first contact
LANDING_TOL = 0.05  # the 5 steps from the first contact on (measured: up to 0.03)
MEAN_TOL = 0.1  # the mean over the 30 steps of the largest error (measured: up to 0.08)
FEET_TOL = 0.1  # the fraction of contact flags that differ (measured: up to 0.05; a wrong foot pairing 0.3-0.6)


def _agreement(obs_a, feet_a, obs_b, feet_b, perm, sign) -> tuple[float, float, float, float]:
    """How far ``obs_b`` is from ``obs_a`` mapped by the signed permutation: the largest error before the first
    contact in either env and over the 5 steps from it on, the mean over the steps of the largest error, and the
    fraction of contact flags that differ (the body and joint terms, then the contacts)."""
    err = np.abs(obs_b - signed_permutation(obs_a, perm, sign))
    cont = err[:, :24].max(-1)
    touch = np.flatnonzero(feet_a.any(-1) | feet_b.any(-1))
    first = touch[0] if len(touch) else len(cont)
    assert first >= 3, "the test's starts have a flight phase"
    return float(cont[:first].max()), float(cont[first:first + 5].max()), float(cont.mean()), float(err[:, 24:].mean())


def _passes(flight, landing, mean, feet) -> bool:
    return flight <= FLIGHT_TOL and landing <= LANDING_TOL and mean <= MEAN_TOL and feet <= FEET_TOL


def _wrong_action_maps():
    out = []
    for k in range(8):  # one sign flipped
        s = list(ACTION_SIGN)
        s[k] = -s[k]
        out.append((f"sign {k}", ACTION_PERM, tuple(s)))
    out.append(("front <-> hind", (2, 3, 0, 1, 6, 7, 4, 5), ACTION_SIGN))  # the x -> -x mirror
    out.append(("no leg swap", tuple(range(8)), ACTION_SIGN))
    return out


def _wrong_obs_maps():
    out = []
    for k in range(24):  # one sign flipped (the contacts are 0 or 1: a flip there is no candidate)
        s = list(OBS_SIGN)
        s[k] = -s[k]
        out.append((f"sign {k}", OBS_PERM, tuple(s)))
    for name, feet in (("feet kept", (24, 25, 26, 27)), ("feet front <-> hind", (25, 24, 27, 26))):
        out.append((name, OBS_PERM[:24] + feet, OBS_SIGN))
    legs = tuple(range(8)) + tuple(range(8, 24)) + OBS_PERM[24:]
    out.append(("joints kept", legs, OBS_SIGN[:8] + (1.0,) * 20))
    return out


@pytest.mark.sim
@pytest.mark.parametrize("start", ["symmetric", "mirrored"])
def test_the_physics_agrees_with_the_maps(start):
    """Env A steps random torques a_t, env B mirror_action(a_t), from a state and its mirror image: B's observation
    is A's mirrored, to rounding while the robot is in the air and within the contact solver's spread after
    touch-down, over 30 steps that include contacts that are not mirror symmetric themselves.  A deliberately
    wrong map (one sign, a wrong leg or foot pairing) fails the same check."""
    state_a, state_b = _start(start)
    actions = 0.3 * np.random.default_rng(0).uniform(-1.0, 1.0, (30, 8))
    env_a, env_b = make_env(ANT_ID), make_env(ANT_ID)
    obs_a, feet_a = _rollout(env_a, state_a, actions)
    obs_b, feet_b = _rollout(env_b, state_b, mirror_action(actions))
    found = _agreement(obs_a, feet_a, obs_b, feet_b, OBS_PERM, OBS_SIGN)
    assert _passes(*found), found
    assert feet_a.any(-1).sum() >= 15  # most of the steps have contacts
    if start == "mirrored":  # contacts that differ from their own mirror image: the foot pairing is tested
        assert (feet_a != feet_a[:, ::-1]).any(-1).sum() >= 10
    for name, perm, sign in _wrong_obs_maps():
        assert not _passes(*_agreement(obs_a, feet_a, obs_b, feet_b, perm, sign)), name
    for name, perm, sign in _wrong_action_maps():
        wrong_b = _rollout(env_b, state_b, signed_permutation(actions, perm, sign))
        assert not _passes(*_agreement(obs_a, feet_a, *wrong_b, OBS_PERM, OBS_SIGN)), name
    env_a.close()
    env_b.close()


# ---------------------------------------------------------------------------------------------- the loss
def _normalizer(rng) -> Normalizer:
    norm = Normalizer(28, 1, 0.99)
    norm.obs_rms.mean = rng.normal(0.0, 0.3, 28)
    norm.obs_rms.var = rng.uniform(0.5, 2.0, 28)
    return norm


class _Symmetrized(torch.nn.Module):
    """A policy mean mirror-equivariant by construction on normalized observations: h(r) + M_a h(M_o r) of the
    raw observation r."""

    def __init__(self, h, norm):
        super().__init__()
        self.h = h
        self.mean = torch.as_tensor(norm.obs_rms.mean, dtype=torch.float32)
        self.std = torch.as_tensor(np.sqrt(norm.obs_rms.var + norm.eps), dtype=torch.float32)

    def forward(self, x):
        r = x * self.std + self.mean
        return self.h(r) + mirror_action(self.h(mirror_obs(r)))


def _batch(rng, norm, n=6, clock=False):
    raw = rng.normal(0.0, 1.0, (n, 28))
    mb = {"obs": torch.as_tensor(norm.obs(raw), dtype=torch.float32),
          "omega": torch.as_tensor(rng.choice([10.0, 25.0], (n, 1)), dtype=torch.float32)}
    if clock:
        mb["clock_next"] = torch.as_tensor(rng.normal(0.0, 1.0, (n, 28)), dtype=torch.float32)
    return mb


def test_the_loss_is_zero_for_an_equivariant_policy_and_positive_otherwise():
    rng = np.random.default_rng(2)
    norm = _normalizer(rng)
    cfg = TrainConfig(variant="mlp", mirror=MirrorConfig(coef=1.0))
    ext = make_extensions(cfg)[-1]
    assert isinstance(ext, Mirror) and ext.module_names == () and ext.columns == ("mirror_loss",)
    ext.bind(norm)
    mb = _batch(rng, norm)
    torch.manual_seed(0)
    agent = build_agent(cfg)
    [loss], log = ext.losses(agent, mb)
    assert loss.item() > 1e-6 and log == {"mirror_loss": pytest.approx(loss.item())}
    agent.policy = _Symmetrized(agent.policy, norm)
    [loss], _ = ext.losses(agent, mb)
    assert loss.item() < 1e-10
    with pytest.raises(CpgbenchError, match="needs the observation normalizer"):
        Mirror(MirrorConfig()).losses(agent, mb)


def test_the_loss_is_the_formula_by_hand_and_reaches_the_policy_and_the_encoder():
    """The clock recipe with a fixed policy omega: x = (q(s | o, W) mean, c_{t+1}), x_mirror from the mirrored
    normalized observation and c_{t+1} turned by the clock shift."""
    rng = np.random.default_rng(3)
    norm = _normalizer(rng)
    shift = 0.7
    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, oscillator="angular", policy_omega_fixed=25.0,
                      mirror=MirrorConfig(coef=0.5, clock_shift=shift))
    torch.manual_seed(0)
    agent = build_agent(cfg)
    ext = make_extensions(cfg)[-1]
    ext.bind(norm)
    mb = _batch(rng, norm, n=4, clock=True)
    [loss], _ = ext.losses(agent, mb)
    # by hand
    mean, std = norm.obs_rms.mean, np.sqrt(norm.obs_rms.var + norm.eps)
    raw = mb["obs"].double().numpy() * std + mean
    obs_m = torch.as_tensor(np.clip((np.array([_by_hand(r) for r in raw]) - mean) / std, -10, 10),
                            dtype=torch.float32)
    c = mb["clock_next"].double().numpy()
    c_m = c.copy()
    c_m[:, 0::2] = math.cos(shift) * c[:, 0::2] - math.sin(shift) * c[:, 1::2]
    c_m[:, 1::2] = math.sin(shift) * c[:, 0::2] + math.cos(shift) * c[:, 1::2]
    w_fixed = torch.full_like(mb["omega"], 25.0)

    def mean_of(o, cn):
        return agent.policy(torch.cat([agent.encode(o, w_fixed)[0], torch.as_tensor(cn, dtype=torch.float32)], -1))

    a, a_m = mean_of(mb["obs"], c), mean_of(obs_m, c_m)
    mirrored = a.reshape(4, 4, 2).flip(1).reshape(4, 8) * torch.tensor([-1.0, 1.0] * 4)  # legs reversed, hips negated
    hand = 0.5 * ((a_m - mirrored) ** 2).sum(-1).mean()
    assert loss.item() > 0
    torch.testing.assert_close(loss, hand, rtol=1e-5, atol=1e-7)
    loss.backward()
    assert agent.policy[0].weight.grad.abs().sum() > 0 and agent.rep.encoder[0].weight.grad.abs().sum() > 0
    assert agent.value_net[0].weight.grad is None  # the value is not part of the term
    # half a period is the pairs negated
    torch.testing.assert_close(rotate_pairs(mb["clock_next"], math.pi), -mb["clock_next"], atol=1e-6, rtol=0)


# ---------------------------------------------------------------------------------------------- config and flag
def test_the_config_round_trips_refuses_bad_input_and_is_ant_only():
    cfg = TrainConfig(mirror=MirrorConfig(coef=0.5, clock_shift=1.0))
    d = json.loads(json.dumps(cfg.to_dict()))
    assert d["mirror"] == {"coef": 0.5, "clock_shift": 1.0} and TrainConfig.from_dict(d) == cfg
    assert TrainConfig.from_stored(d) == cfg
    old = {k: v for k, v in TrainConfig().to_dict().items() if k != "mirror"}  # written before the field
    assert TrainConfig.from_dict(old).mirror is None and TrainConfig.from_stored(old) == TrainConfig()
    assert TrainConfig.from_dict({**d, "mirror": {}}).mirror == MirrorConfig()
    with pytest.raises(CpgbenchError, match="^unknown mirror keys: bogus$"):
        TrainConfig.from_dict({**d, "mirror": {"coef": 1.0, "bogus": 1}})
    with pytest.raises(CpgbenchError, match="mirror.coef must be a finite number"):
        TrainConfig.from_dict({**d, "mirror": {"coef": "1"}})
    with pytest.raises(CpgbenchError, match="must be a MirrorConfig"):
        TrainConfig.from_dict({**d, "mirror": 1.0})
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(CpgbenchError, match="mirror coefficient must be > 0"):
            MirrorConfig(coef=bad)
    with pytest.raises(CpgbenchError, match="mirror clock shift must be a finite angle"):
        MirrorConfig(clock_shift=float("nan"))
    with pytest.raises(CpgbenchError, match="^a mirror term needs AntBulletEnv-v0"):
        TrainConfig(env_id="HalfCheetahBulletEnv-v0", mirror=MirrorConfig())
    assert make_extensions(TrainConfig()) == [] and "mirror_loss" in LOG_COLUMNS
    torch.manual_seed(0)
    a = build_agent(TrainConfig()).state_dict()
    torch.manual_seed(0)
    b = build_agent(cfg).state_dict()  # no modules of its own: the same weights
    assert list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in a)


def test_the_flag_reaches_the_config_and_halfcheetah_is_a_one_line_error(tmp_path):
    import cpgbench_scripts.train_learned as tl

    ap = tl.make_parser()
    assert tl.config_from_args(ap.parse_args(["--mirror", "0.5"])).mirror == MirrorConfig(coef=0.5)
    assert tl.config_from_args(ap.parse_args(["--mirror", "0"])).mirror is None
    assert tl.config_from_args(ap.parse_args([])).mirror is None
    p = run_script("train_learned", "--env", "HalfCheetahBulletEnv-v0", "--mirror", 1, "--out", tmp_path / "x")
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("error:")]
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert len(errors) == 1 and "mirror term needs AntBulletEnv-v0" in errors[0]


# ---------------------------------------------------------------------------------------------- training
@pytest.mark.slow
def test_a_short_run_logs_the_term_and_resumes_exactly(tmp_path):
    args = ["--recipe", "clock", "--warmup", 0, 0, "--omegas", 10, 25, "--mirror", 1, "--num-envs", 2,
            "--n-steps", 64, "--minibatches", 4, "--epochs", 2, "--checkpoint-every", 1, "--workers", 0]
    a, ra = train_split_and_resumed(tmp_path, args, 256)
    assert a["config"]["mirror"] == {"coef": 1.0, "clock_shift": math.pi}
    assert [r["update"] for r in ra] == ["1", "2"]
    assert all(0 < float(r["mirror_loss"]) < float("inf") for r in ra)
