"""The early screen (learned/screen.py): where it looks, how it judges, which seed it trains on, and that a
screened attempt trained on is the run its seed trains unscreened."""

import json
import os
import shutil

import pytest
import torch

from cpgbench.errors import CpgbenchError
from learned import screen
from learned.config import TrainConfig, table_defaults
from learned.extensions import PhaseLockConfig
from learned.trainer import train
from tests.clirun import run_script
from tests.test_faults import ZOO, one_error_line

TINY = dict(num_envs=2, n_steps=64, minibatches=4, epochs=2, workers=0, checkpoint_every=2)


def test_the_default_procedure_is_screened_at_its_086m_checkpoint_at_omega_20_and_25():
    cfg = table_defaults("HalfCheetahBulletEnv-v0", "cvae", "clock-gain4")
    assert screen.screen_steps(cfg) == 860_160  # update 210 of 488, a kept checkpoint (every 30 updates)
    assert screen.screen_steps(cfg) % (3 * cfg.checkpoint_every * cfg.num_envs * cfg.n_steps) == 0
    assert screen.screen_omegas(cfg) == (20.0, 25.0)
    assert screen.screen_omegas(table_defaults("AntBulletEnv-v0", "cvae", "clock-gain4", omegas=(10.0, 25.0))) \
        == (20.0, 25.0)
    assert screen.screen_omegas(TrainConfig(omega_range=(10.0, 16.0), omegas=())) == (14.0, 16.0)
    tiny = TrainConfig(**TINY, timesteps=4 * 128)  # checkpoints every 256 steps: the first past 0.43 x 512
    assert screen.screen_steps(tiny) == 256


def test_an_episode_is_on_the_cycle_within_ten_percent_and_the_screen_needs_every_one():
    rec = lambda obs, cyc=20.0: {"observed_omega": obs, "cycle_omega": cyc}  # noqa: E731
    assert screen.on_cycle([rec(18.1), rec(21.9)])
    assert not screen.on_cycle([rec(20.0), rec(17.9)])
    assert not screen.on_cycle([rec(15.0, 20.0), rec(25.0, 25.0)])  # three quarters of the cycle
    with pytest.raises(CpgbenchError, match="no episodes"):
        screen.on_cycle([])


def _fake(monkeypatch, verdicts, thens=None):
    """train() writes a placeholder checkpoint and logs its calls (and into ``thens`` each call's phase-lock
    coefficient after the switch); the screen answers ``verdicts`` in turn."""
    calls, answers = [], list(verdicts)

    def fake_train(cfg, out, resume=False, progress=True, keep_every=0, stop_at=0):
        calls.append((cfg.seed, os.path.basename(out), resume, stop_at))
        if thens is not None:
            thens.append(cfg.phase_lock.then)
        os.makedirs(out, exist_ok=True)
        open(os.path.join(out, "checkpoint.pt"), "w").close()
        return {}

    def fake_screen(path, omegas, steps=1000, executor=None):
        return answers.pop(0), [{"omega": w, "seed": 0, "observed_omega": 1.0, "cycle_omega": 1.0,
                                 "progress_return": 0.0} for w in omegas]

    monkeypatch.setattr("learned.trainer.train", fake_train)
    monkeypatch.setattr(screen, "screen_checkpoint", fake_screen)
    monkeypatch.setattr(screen, "write_csv", lambda recs, path: None)
    return calls


def test_a_seed_off_the_cycle_is_started_over_with_the_next_and_the_on_one_trained_to_the_end(monkeypatch, tmp_path):
    calls = _fake(monkeypatch, [False, True])
    cfg = TrainConfig(**TINY, timesteps=4 * 128, seed=3)
    rec = screen.train_screened(cfg, str(tmp_path / "run"), restarts=2, say=lambda s: None)
    assert calls == [(3, "seed3", False, 256), (1003, "seed1003", False, 256), (1003, "seed1003", True, 0)]
    assert [(a["seed"], a["on_cycle"]) for a in rec["attempts"]] == [(3, False), (1003, True)]
    assert rec["chosen"] == "seed1003" and rec["total_steps"] == 256 + 512
    assert json.load(open(tmp_path / "run" / "screen.json")) == json.loads(json.dumps(rec))


def test_the_last_attempt_goes_on_whatever_its_screen_and_a_resume_does_not_screen_again(monkeypatch, tmp_path):
    calls = _fake(monkeypatch, [False, False])
    cfg = TrainConfig(**TINY, timesteps=4 * 128, seed=0)
    out = str(tmp_path / "run")
    rec = screen.train_screened(cfg, out, restarts=1, say=lambda s: None)
    assert rec["chosen"] == "seed1000" and [a["on_cycle"] for a in rec["attempts"]] == [False, False]
    assert calls[-1] == (1000, "seed1000", True, 0)
    calls.clear()
    rec = screen.train_screened(cfg, out, restarts=1, resume=True, say=lambda s: None)  # no verdict asked for
    assert calls == [(1000, "seed1000", True, 0)] and rec["chosen"] == "seed1000"
    with pytest.raises(CpgbenchError, match="holds a run already|is not empty"):
        screen.train_screened(cfg, out, restarts=1, say=lambda s: None)
    with pytest.raises(CpgbenchError, match="records seed 0"):
        screen.train_screened(TrainConfig(**TINY, timesteps=4 * 128, seed=5), out, resume=True, say=lambda s: None)
    with pytest.raises(CpgbenchError, match="allows 1"):
        screen.train_screened(cfg, out, restarts=0, resume=True, say=lambda s: None)
    with pytest.raises(CpgbenchError, match="no screened run"):
        screen.train_screened(cfg, str(tmp_path / "none"), resume=True, say=lambda s: None)


def _switched(until=0.43, then=3.0, seed=0):
    """TINY with the feet term at 5 switched to ``then`` at ``until`` (the screen's checkpoint: 256 of 512 steps)."""
    lock = PhaseLockConfig(coef=5.0, signal="feet", until=until, then=then)
    return TrainConfig(**TINY, env_id="HalfCheetahBulletEnv-v0", variant="cvae", recipe="clock", warmup_start=0.0,
                       warmup_end=0.0, timesteps=4 * 128, seed=seed, phase_lock=lock)


def test_the_last_attempt_off_the_cycle_goes_on_at_the_off_coefficient_and_one_on_it_at_the_planned_one(
        monkeypatch, tmp_path):
    thens = []
    calls = _fake(monkeypatch, [False, False], thens)
    rec = screen.train_screened(_switched(), str(tmp_path / "off"), restarts=1, then_off=3.5, say=lambda s: None)
    assert [c[1:] for c in calls] == [("seed0", False, 256), ("seed1000", False, 256), ("seed1000", True, 0)]
    assert thens == [3.0, 3.0, 3.5] and rec["then_off"] == 3.5
    assert rec["attempts"][-1]["phase_lock_then"] == 3.5 and "phase_lock_then" not in rec["attempts"][0]
    thens.clear()
    screen.train_screened(_switched(), str(tmp_path / "off"), restarts=1, then_off=3.5, resume=True,
                          say=lambda s: None)
    assert thens == [3.5]  # a resume goes on at the coefficient the screen chose, without screening again
    with pytest.raises(CpgbenchError, match="records --phase-lock-then-off 3.5"):
        screen.train_screened(_switched(), str(tmp_path / "off"), restarts=1, resume=True, say=lambda s: None)
    thens.clear()
    _fake(monkeypatch, [False, True], thens)
    rec = screen.train_screened(_switched(), str(tmp_path / "on"), restarts=1, then_off=3.5, say=lambda s: None)
    assert thens == [3.0, 3.0, 3.0] and rec["attempts"][-1]["phase_lock_then"] == 3.0


def test_an_off_coefficient_that_would_repay_rollouts_before_the_screen_is_refused_before_any_training(
        monkeypatch, tmp_path):
    calls = _fake(monkeypatch, [False])
    for cfg, then_off, message in ((_switched(until=0.2), 3.5, "rollout at 128 steps"),
                                   (TrainConfig(**TINY, timesteps=4 * 128), 3.5,
                                    "goes with --phase-lock COEF --phase-lock-until"),
                                   (_switched(), -1.0, "must be >= 0")):
        with pytest.raises(CpgbenchError, match=message):
            screen.train_screened(cfg, str(tmp_path / "x"), restarts=0, then_off=then_off, say=lambda s: None)
    assert calls == [] and not os.path.exists(tmp_path / "x")


@pytest.mark.parametrize("args, message", [
    (["--screen", "--train-seeds", "1", "2"], "leave out --train-seeds"),
    (["--screen", "--variant", "mlp"], "the mlp variant has none"),
    (["--screen", "--restarts", "-1", "--timesteps", "4096"], "--restarts must be >= 0"),
    (["--screen", "--timesteps", "4096", "--checkpoint-every", "1"], "is not before the end of the budget"),
    (["--phase-lock-then-off", "3.5"], "goes with --screen"),
    (["--screen", "--timesteps", "100000", "--phase-lock-then-off", "3.5"], "goes with --phase-lock COEF"),
])
def test_screen_options_that_cannot_run_are_one_line_errors(tmp_path, args, message):
    assert message in one_error_line(run_script("train_learned", *args, "--out", tmp_path / "x"))


def _screened_folder(tmp_path, **rec):
    """A screened run's folder: seed 1 stopped at its screen, restart 1001 chosen, with one kept checkpoint (a
    shipped policy's)."""
    out = tmp_path / "hc-run"
    kept = out / "seed1001" / "checkpoints"
    kept.mkdir(parents=True)
    shutil.copy(os.path.join(ZOO, "ant-cvae-clock-fixed25", "checkpoint.pt"), kept / "step-001499136.pt")
    (out / "seed1").mkdir()
    attempts = [{"seed": 1, "run": "seed1", "on_cycle": False}, {"seed": 1001, "run": "seed1001", "on_cycle": True}]
    (out / screen.RECORD).write_text(json.dumps({"seed": 1, "attempts": attempts, "chosen": "seed1001", **rec}))
    return out


def test_the_attempt_a_screened_run_trained_to_the_end_is_found_from_its_record(tmp_path):
    out = _screened_folder(tmp_path, total_steps=2_860_160)
    assert screen.is_screened(str(out)) and not screen.is_screened(str(out / "seed1001"))
    assert screen.screened_attempt(str(out)) == (str(out / "seed1001"), "hc-run-seed1001")
    assert screen.screened_attempt(str(out) + os.sep)[1] == "hc-run-seed1001"
    still = _screened_folder(tmp_path / "b")  # no total_steps: the chosen attempt is still training
    with pytest.raises(CpgbenchError, match="seed1001 is still training"):
        screen.screened_attempt(str(still))
    assert screen.screened_attempt(str(still), finished=False)[0] == str(still / "seed1001")
    none = _screened_folder(tmp_path / "c", chosen=None)  # every attempt so far still before its screen
    with pytest.raises(CpgbenchError, match="no attempt past its screen yet"):
        screen.screened_attempt(str(none), finished=False)


@pytest.mark.sim
def test_select_checkpoint_takes_a_screened_runs_folder_and_checks_the_chosen_attempts_candidates(tmp_path):
    out = _screened_folder(tmp_path)
    args = ["select_checkpoint", "--run", out, "--last", 1, "--omegas", 10, 25, "--seeds", 1, "--steps", 60,
            "--min-progress", 0, "--workers", 0, "--out", tmp_path / "sel"]
    assert "seed1001 is still training" in one_error_line(run_script(*args))
    assert not os.path.exists(tmp_path / "sel")  # refused before any work
    p = run_script(*args, "--candidates-only")  # while it trains, its candidates so far
    assert p.returncode == 0, p.stderr[-2000:]
    assert os.listdir(tmp_path / "sel" / "candidates") == ["hc-run-seed1001-1.499M.json"]
    row = json.loads((tmp_path / "sel" / "candidates" / "hc-run-seed1001-1.499M.json").read_text())
    assert row["checkpoint"] == str(out / "seed1001" / "checkpoints" / "step-001499136.pt")


@pytest.mark.slow
def test_a_screened_attempt_trained_on_is_the_run_its_seed_trains_unscreened(tmp_path):
    cfg = TrainConfig(variant="cvae", recipe="clock", oscillator="angular", timesteps=4 * 128, seed=2, **TINY)
    train(cfg, str(tmp_path / "plain"), progress=False)
    rec = screen.train_screened(cfg, str(tmp_path / "screened"), restarts=0, progress=False, say=lambda s: None)
    att = rec["attempts"][0]
    assert rec["chosen"] == "seed2" and att["at_steps"] == 256 and isinstance(att["on_cycle"], bool)
    assert sorted(att["episodes"]) == ["20", "25"]  # screened at two thirds up p(omega) = {10, 25} and its top
    assert os.path.exists(tmp_path / "screened" / "seed2" / "screen.csv")
    a = torch.load(tmp_path / "plain" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "screened" / "seed2" / "checkpoint.pt", weights_only=True)
    assert a["timesteps"] == b["timesteps"] == 512
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)


@pytest.mark.slow
def test_an_attempt_off_the_cycle_at_the_off_coefficient_is_the_run_that_coefficient_trains_from_the_start(
        monkeypatch, tmp_path):
    """The screen says off (forced: a tiny run's gait is whatever it is); the attempt goes on at --phase-lock-then-off
    and ends with the weights of the run trained with that coefficient after the switch from the start."""
    from learned.checkpoint import load_checkpoint

    train(_switched(then=3.5, seed=2), str(tmp_path / "plain"), progress=False)
    monkeypatch.setattr(screen, "screen_checkpoint", lambda path, omegas, steps=1000, executor=None: (False, [
        {"omega": w, "seed": 0, "observed_omega": 1.0, "cycle_omega": 2.0, "progress_return": 0.0} for w in omegas]))
    rec = screen.train_screened(_switched(seed=2), str(tmp_path / "screened"), restarts=0, then_off=3.5,
                                progress=False, say=lambda s: None)
    assert rec["chosen"] == "seed2" and rec["attempts"][0]["phase_lock_then"] == 3.5
    a = load_checkpoint(str(tmp_path / "plain" / "checkpoint.pt"))
    b = load_checkpoint(str(tmp_path / "screened" / "seed2" / "checkpoint.pt"))
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    assert b["config_obj"] == a["config_obj"]
    assert b["config_changes"] == [{"timesteps": 256, "field": "phase_lock", "from": {"until": 0.43, "then": 3.0},
                                    "to": {"until": 0.43, "then": 3.5}}]
