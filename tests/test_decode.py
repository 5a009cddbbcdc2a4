"""The clock recipe's clock-decoding term (TrainConfig.clock_decode, issue 6): what it measures, and that the
trainer pays, logs, fits, checkpoints and resumes it."""

import csv
from dataclasses import replace

import numpy as np
import pytest
import torch

from cpgbench.errors import CpgbenchError
from learned.checkpoint import build_agent
from learned.clock import advance, project_to_cycle
from learned.config import TrainConfig, table_defaults
from learned.policy import LearnedController
from learned.trainer import DECODE_CLIP, clock_decode_error, train

TINY = dict(num_envs=2, n_steps=64, minibatches=4, epochs=2, workers=0, checkpoint_every=2)


def test_decode_error_is_the_capped_mean_square_over_the_observation():
    pred = np.zeros((3, 4))
    target = np.array([[1.0, 1.0, 1.0, 1.0], [2.0, 0.0, 0.0, 0.0], [10.0, 10.0, 0.0, 0.0]])
    np.testing.assert_allclose(clock_decode_error(pred, target), [1.0, 1.0, DECODE_CLIP])


def test_the_term_is_met_by_a_motion_locked_to_the_clock_and_not_by_one_at_another_frequency():
    """Fitted as the trainer fits it (least squares of D(c_t, omega) on o_t), the clock decoder predicts an
    observation that is a function of the clock's phase and cannot predict one that turns at another rate:
    the gait of a run that walks with one gait (~9 rad/s) beside a clock at 22.9 rad/s pays about its variance."""
    torch.manual_seed(0)
    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, oscillator="angular", clock_decode=1.0, hidden=64)
    agent = build_agent(cfg)
    dt, n, d = 0.0165, 1200, 28
    c = project_to_cycle(np.tile([2.4, 0.0], d // 2)[None], cfg.r0)
    clocks = []
    for _ in range(n):
        clocks.append(c[0])
        c = advance(c, np.array([25.0]), dt, cfg.oscillator, cfg.r0)
    clocks = np.array(clocks)
    phase = np.arctan2(clocks[:, 1], clocks[:, 0])
    t = np.arange(n) * dt
    locked = np.stack([np.sin(phase + k) * (1 + k % 3) / 2 for k in range(d)], 1)  # a function of the phase
    other = np.stack([np.sin(9.0 * t + k) * (1 + k % 3) / 2 for k in range(d)], 1)  # a gait at 9 rad/s
    w = torch.full((n, 1), 25.0)
    cc = torch.as_tensor(clocks, dtype=torch.float32)
    errors = {}
    for name, o in (("locked", locked), ("other", other)):
        dec = build_agent(cfg).clock_decoder
        agent.clock_decoder = dec
        opt = torch.optim.Adam(dec.parameters(), lr=3e-3)
        target = torch.as_tensor(o, dtype=torch.float32)
        for _ in range(400):
            loss = 0.5 * ((agent.decode_clock(cc, w) - target) ** 2).sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            errors[name] = float(clock_decode_error(agent.decode_clock(cc, w).numpy(), o).mean())
    variance = float(other.var(0).mean())
    assert errors["locked"] < 0.05 * variance
    assert errors["other"] > 0.7 * variance


def test_configs_and_the_preset():
    f = table_defaults("AntBulletEnv-v0", "cvae", "clock-fixed")
    g = table_defaults("AntBulletEnv-v0", "cvae", "clock-decode")
    assert g.clock_decode == 1.0 and f.clock_decode == 0.0
    assert {k for k in g.to_dict() if g.to_dict()[k] != f.to_dict()[k]} == {"clock_decode"}
    assert table_defaults("AntBulletEnv-v0", "cvae", "clock-decode", clock_decode=0.5).clock_decode == 0.5
    assert table_defaults("AntBulletEnv-v0", "mlp", "clock-decode").clock_decode == 0.0  # plain PPO
    for bad in (dict(recipe="thesis"), dict(recipe="warmup-floor"), dict(variant="mlp", recipe="thesis")):
        with pytest.raises(CpgbenchError, match="clock-decoding term needs"):
            TrainConfig(**{"clock_decode": 1.0, **bad})
    with pytest.raises(CpgbenchError, match="needs beta > 0"):
        TrainConfig(recipe="clock", clock_decode=1.0, beta=0.0)
    for bad in (-1.0, float("nan")):
        with pytest.raises(CpgbenchError, match="clock decode coefficient"):
            TrainConfig(recipe="clock", clock_decode=bad)
    assert build_agent(f).clock_decoder is None and build_agent(g).clock_decoder is not None


@pytest.mark.slow
def test_the_term_is_paid_logged_fitted_checkpointed_and_resumed(tmp_path):
    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, oscillator="angular", clock_decode=1.0,
                      warmup_start=0.0, warmup_end=0.0, timesteps=4 * 128, **TINY)
    train(cfg, str(tmp_path / "full"), progress=False)
    rows = list(csv.DictReader(open(tmp_path / "full" / "progress.csv")))
    dec = [float(r["decode_error"]) for r in rows]
    err = [float(r["tracking_error"]) for r in rows]
    intr = [float(r["intrinsic"]) for r in rows]
    assert all(0 < x <= DECODE_CLIP for x in dec) and all(np.isfinite(float(r["decode_loss"])) for r in rows)
    # no ramp, beta 1, coefficient 1: each step pays the tracking error and the decoding error
    assert intr == pytest.approx([-(e + x) for e, x in zip(err, dec)], rel=1e-6)
    a = torch.load(tmp_path / "full" / "checkpoint.pt", weights_only=True)
    assert any(k.startswith("clock_decoder.") for k in a["model"])
    init = build_agent(cfg).state_dict()  # the fit moves the decoder
    assert any(not torch.equal(a["model"][k], init[k]) for k in init if k.startswith("clock_decoder."))
    # stopped after 2 updates and resumed: the same weights, decoder included
    train(replace(cfg, timesteps=2 * 128), str(tmp_path / "half"), progress=False)
    train(cfg, str(tmp_path / "half"), resume=True, progress=False)
    b = torch.load(tmp_path / "half" / "checkpoint.pt", weights_only=True)
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    ctrl = LearnedController(str(tmp_path / "full" / "checkpoint.pt"))
    ctrl.reset(15.0, 0)
    assert np.all(np.isfinite(ctrl.act(np.zeros(28))))
    # without the term: no decoder, nothing logged
    train(replace(cfg, clock_decode=0.0, timesteps=128), str(tmp_path / "off"), progress=False)
    row = next(csv.DictReader(open(tmp_path / "off" / "progress.csv")))
    assert row["decode_error"] == "nan" and row["decode_loss"] == "nan"
    off = torch.load(tmp_path / "off" / "checkpoint.pt", weights_only=True)
    assert not any(k.startswith("clock_decoder.") for k in off["model"])
    # switched on for a run that already trained without it (--resume --change clock_decode): the decoder is
    # added, the change recorded; without --change the resume refuses, and only CHANGEABLE fields may change
    on = replace(cfg, timesteps=256)
    with pytest.raises(CpgbenchError, match="different settings .clock_decode."):
        train(on, str(tmp_path / "off"), resume=True, progress=False)
    with pytest.raises(CpgbenchError, match="cannot change lr"):
        train(on, str(tmp_path / "off"), resume=True, progress=False, change=("lr",))
    train(on, str(tmp_path / "off"), resume=True, progress=False, change=("clock_decode",))
    rows = list(csv.DictReader(open(tmp_path / "off" / "progress.csv")))
    assert rows[0]["decode_error"] == "nan" and 0 < float(rows[1]["decode_error"]) <= DECODE_CLIP
    ck = torch.load(tmp_path / "off" / "checkpoint.pt", weights_only=True)
    assert ck["config_changes"] == [{"timesteps": 128, "field": "clock_decode", "from": 0.0, "to": 1.0}]
    assert any(k.startswith("clock_decoder.") for k in ck["model"]) and ck["config"]["clock_decode"] == 1.0
    # and off again: the decoder is dropped, both changes recorded
    train(replace(on, clock_decode=0.0, timesteps=384), str(tmp_path / "off"), resume=True, progress=False,
          change=("clock_decode",))
    ck = torch.load(tmp_path / "off" / "checkpoint.pt", weights_only=True)
    assert [c["to"] for c in ck["config_changes"]] == [1.0, 0.0] and ck["config_changes"][1]["timesteps"] == 256
    assert not any(k.startswith("clock_decoder.") for k in ck["model"])
