"""The phase-lock term (learned/extensions/phase_lock.py): its share against the analytic values, its resets, its
config and its place in a training run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from clirun import run_script, train_split_and_resumed

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError
from cpgbench.robots import CONTROL_DT
from learned.config import TrainConfig
from learned.extensions import PhaseLock, PhaseLockConfig, Step, make_extensions
from learned.extensions.phase_lock import MOTION_FLOOR, PhaseLockAverages

HC = "HalfCheetahBulletEnv-v0"
LOCK = dict(env_id=HC, variant="cvae", recipe="clock", beta=1.0, oscillator="angular")


def run_share(freq_joint: float, freq_clock: float, amp: float = 1.0, seconds: float = 12.0, tau: float = 1.0,
              n_joints: int = 6, offset: float = 0.3) -> np.ndarray:
    """The share per step for joints moving as offset + amp cos(freq_joint t + theta_j) against a clock at
    freq_clock (one env)."""
    avg = PhaseLockAverages(1, n_joints, tau)
    theta = np.linspace(0.0, 2.0, n_joints)
    out = []
    for k in range(int(seconds / CONTROL_DT)):
        t = k * CONTROL_DT
        q = offset + amp * np.cos(freq_joint * t + theta)[None]
        out.append(avg.update(q, np.array([freq_clock * t]))[0])
    return np.array(out)


def test_motion_at_the_clock_has_share_one_less_the_floor():
    s = run_share(22.9, 22.9, amp=1.0)
    var = 0.5  # amp^2 / 2 per joint
    assert s[-1] == pytest.approx(var / (var + MOTION_FLOOR), abs=0.02)
    warm = math.ceil(1.0 / CONTROL_DT)
    assert s[: warm - 1].max() == 0.0 and s[warm - 1] > 0.5  # paid from one time constant on


def test_another_stride_beats_against_the_clock():
    # a 17 rad/s stride against a 22.9 rad/s clock, tau = 1 s: power share ~ 1 / (1 + (5.9 tau)^2) ~ 0.03
    s = run_share(17.0, 22.9, seconds=30.0)[-600:]
    assert s.mean() == pytest.approx(0.5 / (0.5 + MOTION_FLOOR) / (1.0 + 5.9**2), abs=0.003)


def test_the_averages_are_the_exactly_weighted_moments_of_the_history():
    """Against the weights alpha (1 - alpha)^(n - k), normalized, over the whole history, by brute force: the
    bias correction and the mean removal from the demodulated term included, on a noisy signal with an offset."""
    rng = np.random.default_rng(0)
    tau, n_joints = 1.0, 2
    avg = PhaseLockAverages(1, n_joints, tau)
    q = 0.4 + np.cumsum(rng.normal(0.0, 0.1, (250, n_joints)), 0)
    phase = np.cumsum(rng.uniform(0.2, 0.5, 250))
    alpha = CONTROL_DT / tau
    for n in range(1, 251):
        share = avg.update(q[n - 1][None], phase[n - 1 : n])[0]
        if n in (61, 100, 250):
            w = alpha * (1.0 - alpha) ** np.arange(n - 1, -1, -1)
            w /= w.sum()
            e = np.exp(-1j * phase[:n])
            mean = w @ q[:n]
            z = w @ (q[:n] * e[:, None]) - mean * (w @ e)
            var = (w @ q[:n] ** 2 - mean**2).sum()
            assert share == pytest.approx(2 * (np.abs(z) ** 2).sum() / (var + n_joints * MOTION_FLOOR), rel=1e-9)


def test_standing_still_and_tremor_pay_nothing():
    assert run_share(22.9, 22.9, amp=0.0)[-1] < 1e-12
    assert run_share(22.9, 22.9, amp=0.05)[-1] < 0.03  # variance 0.00125, far below the floor


def test_reset_restarts_one_env_only():
    avg = PhaseLockAverages(2, 3, 1.0)
    for k in range(200):
        share = avg.update(np.cos(22.9 * k * CONTROL_DT + np.zeros((2, 3))), np.full(2, 22.9 * k * CONTROL_DT))
    assert (share > 0.8).all()
    avg.reset(np.array([True, False]))
    share = avg.update(np.ones((2, 3)), np.zeros(2))
    assert share[0] == 0.0 and share[1] > 0.8
    fresh = PhaseLockAverages(1, 3, 1.0)
    fresh.update(np.ones((1, 3)), np.zeros(1))
    for k in range(100):  # env 0 goes on as a fresh start would: every average was cleared, not just the count
        q, ph = np.sin(17.0 * k * CONTROL_DT + np.zeros((2, 3))), np.full(2, 22.9 * k * CONTROL_DT)
        assert avg.update(q, ph)[0] == pytest.approx(fresh.update(q[:1], ph[:1])[0], abs=1e-12)


def test_reward_follows_the_ramp_and_resets_at_episode_ends():
    ext = PhaseLock(PhaseLockConfig(coef=3.0), HC)
    ext.reset(2)
    obs = np.zeros((2, 26))
    for k in range(100):
        t = k * CONTROL_DT
        obs[:, robot_spec(HC).joint_position_slice] = np.cos(22.9 * t)
        clock = torch.tensor([[math.cos(22.9 * t), math.sin(22.9 * t)]] * 2).repeat(1, 13)
        done = np.array([k == 99, False])
        r = ext.reward(None, Step(omega=torch.ones(2, 1), clock_next=clock, next_obs=obs, weight=0.25, done=done))
    assert r[0] == pytest.approx(r[1]) and r[1] == pytest.approx(3.0 * 0.25 * 0.5 / 0.55, abs=0.02)
    assert ext.avg.steps.tolist() == [0, 100]
    assert ext.rollout_log(100)["phase_share"] > 0.0 and ext.rollout_log(100)["phase_share"] == 0.0


def test_the_feet_signal_pays_a_stride_at_the_clock_and_not_joints_at_it_over_another_stride():
    """``signal="feet"`` reads the limbs' contact flags (ffoot, bfoot on HalfCheetah), not the joints: joints at the
    clock's frequency over feet that touch down at three quarters of it pay the joints' term and little of the
    feet's; feet at the clock's frequency pay the feet's term whatever the joints do."""
    spec = robot_spec(HC)
    feet = np.arange(spec.obs_dim)[spec.contact_slice][list(spec.limb_index)]
    assert [spec.foot_names[i] for i in spec.limb_index] == ["ffoot", "bfoot"]

    def shares(stride: float) -> dict:
        out = {}
        for signal in ("joints", "feet"):
            ext = PhaseLock(PhaseLockConfig(signal=signal), HC)
            ext.reset(1)
            obs = np.zeros((1, spec.obs_dim))
            for k in range(400):
                t = k * CONTROL_DT
                obs[:, spec.joint_position_slice] = np.cos(22.9 * t)
                obs[:, feet] = [np.cos(stride * t) > 0, np.cos(stride * t + math.pi) > 0]  # a bound: legs alternate
                obs[:, spec.contact_slice.start + 1] = 1.0  # a shin that stays on the ground: not read
                clock = torch.tensor([[math.cos(22.9 * t), math.sin(22.9 * t)]]).repeat(1, 13)
                r = ext.reward(None, Step(omega=torch.ones(1, 1), clock_next=clock, next_obs=obs, weight=1.0,
                                          done=np.zeros(1, dtype=bool)))
            out[signal] = float(r[0])
        return out

    on, off = shares(22.9), shares(0.75 * 22.9)
    assert on["joints"] == pytest.approx(off["joints"]) and on["joints"] > 0.85
    # a 0/1 square wave of duty 1/2: fundamental 2 / pi, so 2 |Z|^2 = 2 / pi^2 of variance 1/4 per foot
    assert on["feet"] == pytest.approx((2 / math.pi**2) / (0.25 + 0.05), abs=0.03)
    assert off["feet"] < 0.1


def test_config_checks_and_round_trip():
    cfg = TrainConfig(**LOCK, phase_lock=PhaseLockConfig(coef=0.5, tau=0.5))
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    assert [type(e) for e in make_extensions(cfg)] == [PhaseLock]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(CpgbenchError, match="coefficient must be > 0"):
            PhaseLockConfig(coef=bad)
    with pytest.raises(CpgbenchError, match="time constant"):
        PhaseLockConfig(tau=0.001)
    with pytest.raises(CpgbenchError, match="signal must be one of joints, feet"):
        PhaseLockConfig(signal="torso")
    feet = TrainConfig(**LOCK, phase_lock=PhaseLockConfig(signal="feet"))
    assert TrainConfig.from_dict(feet.to_dict()) == feet
    old = {**cfg.to_dict(), "phase_lock": {"coef": 0.5, "tau": 0.5}}  # stored before the signal and the schedule
    assert TrainConfig.from_dict(old).phase_lock == PhaseLockConfig(coef=0.5, tau=0.5, signal="joints", until=1.0)
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(CpgbenchError, match="until"):
            PhaseLockConfig(until=bad)
    with pytest.raises(CpgbenchError, match="then"):
        PhaseLockConfig(until=0.5, then=-1.0)
    with pytest.raises(CpgbenchError, match="needs the clock recipe"):
        TrainConfig(env_id=HC, phase_lock=PhaseLockConfig())
    with pytest.raises(CpgbenchError, match="needs beta > 0"):
        TrainConfig(**{**LOCK, "beta": 0.0}, phase_lock=PhaseLockConfig())
    with pytest.raises(CpgbenchError, match="unknown phase_lock keys: width"):
        TrainConfig.from_dict({**cfg.to_dict(), "phase_lock": {"coef": 1.0, "width": 2}})
    with pytest.raises(CpgbenchError, match="phase_lock.coef"):
        TrainConfig.from_dict({**cfg.to_dict(), "phase_lock": {"coef": "1"}})


def test_the_coefficient_switches_at_until_and_the_reward_follows_it():
    lock = PhaseLockConfig(coef=5.0, until=0.43, then=1.0)
    assert [lock.coef_at(p) for p in (0.0, 0.4299, 0.43, 0.9)] == [5.0, 5.0, 1.0, 1.0]
    assert PhaseLockConfig(coef=5.0).coef_at(0.999) == 5.0  # until 1: the whole run
    paid = {}
    for progress in (0.2, 0.5):
        ext = PhaseLock(lock, HC)
        ext.reset(1)
        obs = np.zeros((1, 26))
        for k in range(100):
            t = k * CONTROL_DT
            obs[:, robot_spec(HC).joint_position_slice] = np.cos(22.9 * t)
            clock = torch.tensor([[math.cos(22.9 * t), math.sin(22.9 * t)]]).repeat(1, 13)
            r = ext.reward(None, Step(omega=torch.ones(1, 1), clock_next=clock, next_obs=obs, weight=1.0,
                                      done=np.zeros(1, dtype=bool), progress=progress))
        paid[progress] = float(r[0])
    assert paid[0.2] > 0.0 and paid[0.5] == pytest.approx(paid[0.2] / 5.0)


def test_a_resume_may_change_only_the_coefficient_still_to_come():
    from learned.trainer import phase_lock_change

    def cfg(**lock):
        return TrainConfig(**LOCK, timesteps=4096, num_envs=2, n_steps=128,
                           phase_lock=PhaseLockConfig(coef=5.0, **lock))

    at = 2048  # half the run: rollouts at 0, 256, ..., 1792 steps are done
    assert phase_lock_change(cfg(), cfg(until=0.5, then=1.0), at) == {
        "timesteps": at, "field": "phase_lock", "from": {"until": 1.0, "then": 0.0}, "to": {"until": 0.5, "then": 1.0}}
    assert phase_lock_change(cfg(until=0.9), cfg(until=0.5, then=2.0), at)["to"] == {"until": 0.5, "then": 2.0}
    for new in (cfg(until=0.4, then=1.0), cfg(until=0.25)):  # the rollout at 1792 (or 1024) steps paid 5
        with pytest.raises(CpgbenchError, match="would change the phase-lock coefficient of the rollout at"):
            phase_lock_change(cfg(), new, at)
    with pytest.raises(CpgbenchError, match=r"rollout at 1024 steps \(1 -> 2\)"):
        phase_lock_change(cfg(until=0.25, then=1.0), cfg(until=0.25, then=2.0), at)


def test_a_resume_may_not_move_the_switch_before_the_resume_point_by_changing_the_budget():
    """The switch is a fraction of the budget: a longer budget at a resume past the switch would pay the next
    rollouts the first coefficient again, so it is refused; one that keeps every done rollout's coefficient is
    recorded as a budget change."""
    from learned.trainer import budget_change

    def cfg(timesteps, until=0.5):
        return TrainConfig(**LOCK, timesteps=timesteps, num_envs=2, n_steps=128, warmup_start=0.0, warmup_end=0.0,
                           phase_lock=PhaseLockConfig(coef=5.0, until=until, then=1.0))  # no ramp: the arm's

    # at 3072 of 4096 the rollouts at 2048-2816 paid 1; under 8192 they would have paid 5
    with pytest.raises(CpgbenchError, match=r"--timesteps 8192 .* rollout at 2048 steps \(1 -> 5\)"):
        budget_change(cfg(4096), cfg(8192), 3072)
    assert budget_change(cfg(4096), cfg(8192), 1792)["to"] == 8192  # before the switch under both
    assert budget_change(cfg(4096), cfg(8192, until=0.25), 3072)["to"] == 8192  # the same step, 2048, under both


def test_reward_before_reset_is_a_clear_error():
    ext = PhaseLock(PhaseLockConfig(), HC)
    step = Step(omega=torch.ones(1, 1), clock_next=torch.zeros(1, 26), next_obs=np.zeros((1, 26)), weight=1.0,
                done=np.zeros(1, dtype=bool))
    with pytest.raises(CpgbenchError, match="Extension.reset"):
        ext.reward(None, step)


def test_the_flag_sets_the_term_and_bad_use_is_a_one_line_error(tmp_path):
    import cpgbench_scripts.train_learned as tl

    ap = tl.make_parser()
    hc = ["--env", HC]
    assert tl.config_from_args(ap.parse_args([*hc, "--phase-lock", "0.5"])).phase_lock == PhaseLockConfig(coef=0.5)
    assert tl.config_from_args(ap.parse_args([*hc, "--phase-lock", "0"])).phase_lock is None
    assert tl.config_from_args(ap.parse_args(hc)).phase_lock is None
    assert tl.config_from_args(ap.parse_args([*hc, "--phase-lock", "5", "--phase-lock-signal", "feet"])).phase_lock \
        == PhaseLockConfig(coef=5.0, signal="feet")
    assert tl.config_from_args(ap.parse_args([*hc, "--phase-lock", "5", "--phase-lock-until", "0.43",
                                              "--phase-lock-then", "1"])).phase_lock \
        == PhaseLockConfig(coef=5.0, until=0.43, then=1.0)
    for bad, says in ((["--phase-lock-signal", "feet"], "--phase-lock-signal goes with --phase-lock COEF"),
                      (["--phase-lock-until", "0.5"], "--phase-lock-until goes with --phase-lock COEF"),
                      (["--phase-lock", "1", "--phase-lock-then", "1"], "goes with --phase-lock-until"),
                      (["--phase-lock", "1", "--phase-lock-until", "1", "--phase-lock-then", "2"], "never paid"),
                      (["--phase-lock", "1", "--phase-lock-until", "2"], "until (--phase-lock-until) must be in")):
        p = run_script("train_learned", *hc, *bad, "--out", tmp_path / "y")
        assert p.returncode == 2 and says in p.stderr and "Traceback" not in p.stderr, p.stderr
    p = run_script("train_learned", *hc, "--variant", "mlp", "--phase-lock", 1, "--out", tmp_path / "x")
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("error:")]
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert len(errors) == 1 and "phase-lock term needs the clock recipe" in errors[0]


@pytest.mark.slow
def test_a_short_run_pays_and_logs_the_share_and_resumes_exactly(tmp_path):
    # two rollouts per segment: the averages carry over a rollout's end and restart at the re-seeding after a checkpoint
    args = ["--env", HC, "--warmup", 0, 0, "--phase-lock", 1, "--num-envs", 2, "--n-steps", 128,
            "--minibatches", 4, "--epochs", 2, "--checkpoint-every", 2, "--workers", 0]
    a, ra = train_split_and_resumed(tmp_path, args, 1024)
    assert a["config"]["phase_lock"] == {"coef": 1.0, "tau": 1.0, "signal": "joints", "until": 1.0, "then": 0.0}
    assert len(ra) == 4 and all(0.0 < float(r["phase_share"]) <= 1.0 for r in ra)


@pytest.mark.slow
def test_a_resume_that_switches_the_coefficient_later_is_the_run_switched_from_the_start(tmp_path):
    """Trained with coefficient 5 to a checkpoint, then resumed with --phase-lock-until/--phase-lock-then: the same
    weights and log as the run with that schedule from the start (the early screen's use: a heavy term up to the
    screen, a lighter one after it); the switch changes the weights (a run never switched ends elsewhere)."""
    from learned.checkpoint import load_checkpoint
    from learned.trainer import train

    def cfg(**lock):
        return TrainConfig(**LOCK, warmup_start=0.0, warmup_end=0.0, timesteps=1024, num_envs=2, n_steps=128,
                           minibatches=4, epochs=2, checkpoint_every=2, workers=0,
                           phase_lock=PhaseLockConfig(coef=5.0, signal="feet", **lock))

    switched = cfg(until=0.5, then=1.0)
    train(switched, str(tmp_path / "from-start"), progress=False)
    train(cfg(), str(tmp_path / "resumed"), progress=False, stop_at=512)
    with pytest.raises(CpgbenchError, match="rollout at 256 steps"):
        train(cfg(until=0.25, then=1.0), str(tmp_path / "resumed"), resume=True, progress=False)
    train(switched, str(tmp_path / "resumed"), resume=True, progress=False)
    train(cfg(), str(tmp_path / "never"), progress=False)
    a, b, c = (load_checkpoint(str(tmp_path / d / "checkpoint.pt")) for d in ("from-start", "resumed", "never"))
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    assert any(not torch.equal(a["model"][k], c["model"][k]) for k in a["model"])
    assert b["config_changes"] == [{"timesteps": 512, "field": "phase_lock", "from": {"until": 1.0, "then": 0.0},
                                    "to": {"until": 0.5, "then": 1.0}}]
    assert b["config_obj"] == switched
