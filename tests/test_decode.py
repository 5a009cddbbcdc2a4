"""The clock recipe's clock-decoding term (TrainConfig.clock_decode, issue 6) in its two forms: what it measures,
and that the trainer pays, logs, fits, checkpoints and resumes it."""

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
from learned.trainer import DECODE_CLIP, clock_decode_error, clock_decode_gain, train

TINY = dict(num_envs=2, n_steps=64, minibatches=4, epochs=2, workers=0, checkpoint_every=2)


def test_decode_error_is_the_capped_mean_square_over_the_observation():
    pred = np.zeros((3, 4))
    target = np.array([[1.0, 1.0, 1.0, 1.0], [2.0, 0.0, 0.0, 0.0], [10.0, 10.0, 0.0, 0.0]])
    np.testing.assert_allclose(clock_decode_error(pred, target), [1.0, 1.0, DECODE_CLIP])


def test_the_gain_is_the_omega_decoders_capped_error_less_the_clock_decoders():
    target = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    pred = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 0.0], [3.0, 3.0]])
    base = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [10.0, 10.0]])
    np.testing.assert_allclose(clock_decode_gain(pred, base, target), [1.0 - 0.5, -1.0, 0.0, 0.0])


def _clock_signals(cfg: TrainConfig, n: int = 1200, d: int = 28):
    """The clock at 25 (22.9 rad/s) over n steps, and observations that are a function of its phase ("locked"),
    that turn at 9 rad/s as a run that walks with one gait does ("other"), and that stand still ("still")."""
    dt = 0.0165
    c = project_to_cycle(np.tile([2.4, 0.0], d // 2)[None], cfg.r0)
    clocks = []
    for _ in range(n):
        clocks.append(c[0])
        c = advance(c, np.array([25.0]), dt, cfg.oscillator, cfg.r0)
    clocks = np.array(clocks)
    phase = np.arctan2(clocks[:, 1], clocks[:, 0])
    t = np.arange(n) * dt
    signals = {"locked": np.stack([np.sin(phase + k) * (1 + k % 3) / 2 for k in range(d)], 1),
               "other": np.stack([np.sin(9.0 * t + k) * (1 + k % 3) / 2 for k in range(d)], 1),
               "still": np.tile(np.linspace(-1.0, 1.0, d), (n, 1))}
    return torch.as_tensor(clocks, dtype=torch.float32), signals


def _fit(decode, params, target: np.ndarray) -> np.ndarray:
    """Least squares of a decoder on ``target``, as ppo_update fits it; returns its prediction."""
    opt = torch.optim.Adam(params, lr=3e-3)
    y = torch.as_tensor(target, dtype=torch.float32)
    for _ in range(400):
        loss = 0.5 * ((decode() - y) ** 2).sum(-1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return decode().numpy()


def test_the_term_is_met_by_a_motion_locked_to_the_clock_and_not_by_one_at_another_frequency():
    """Fitted as the trainer fits it (least squares of D(c_t, omega) on o_t), the clock decoder predicts an
    observation that is a function of the clock's phase and cannot predict one that turns at another rate:
    the gait of a run that walks with one gait (~9 rad/s) beside a clock at 22.9 rad/s pays about its variance."""
    torch.manual_seed(0)
    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, oscillator="angular", clock_decode=1.0, hidden=64)
    cc, signals = _clock_signals(cfg)
    w = torch.full((len(cc), 1), 25.0)
    errors = {}
    for name in ("locked", "other"):
        agent = build_agent(cfg)
        pred = _fit(lambda a=agent: a.decode_clock(cc, w), agent.clock_decoder.parameters(), signals[name])
        errors[name] = float(clock_decode_error(pred, signals[name]).mean())
    variance = float(signals["other"].var(0).mean())
    assert errors["locked"] < 0.05 * variance
    assert errors["other"] > 0.7 * variance


def test_the_gain_pays_for_motion_locked_to_the_clock_and_not_for_standing_still_or_another_frequency():
    """The gain form (D_0(omega) fitted beside D(c_t, omega)): about the variance for a motion that is a function
    of the clock's phase, about 0 for one at 9 rad/s and for a constant observation — which the penalty form
    pays nothing for, so that standing still met it (session 20)."""
    torch.manual_seed(0)
    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, oscillator="angular", clock_decode=1.0,
                      clock_decode_form="gain", hidden=64)
    cc, signals = _clock_signals(cfg)
    w = torch.full((len(cc), 1), 25.0)
    variance = float(signals["locked"].var(0).mean())
    gains = {}
    for name, o in signals.items():
        agent = build_agent(cfg)
        pred_c = _fit(lambda a=agent: a.decode_clock(cc, w), agent.clock_decoder.parameters(), o)
        pred_0 = _fit(lambda a=agent: a.decode_omega(w), agent.omega_decoder.parameters(), o)
        gains[name] = float(clock_decode_gain(pred_c, pred_0, o).mean())
        if name == "still":
            assert float(clock_decode_error(pred_c, o).mean()) < 0.01 * variance  # the penalty's optimum
    assert gains["locked"] > 0.9 * variance
    assert abs(gains["other"]) < 0.3 * variance
    assert abs(gains["still"]) < 0.01 * variance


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
    assert build_agent(g).omega_decoder is None
    h = table_defaults("AntBulletEnv-v0", "cvae", "clock-gain")
    assert {k for k in h.to_dict() if h.to_dict()[k] != f.to_dict()[k]} == {"clock_decode", "clock_decode_form"}
    assert (h.clock_decode, h.clock_decode_form) == (1.0, "gain")
    assert build_agent(h).clock_decoder is not None and build_agent(h).omega_decoder is not None
    with pytest.raises(CpgbenchError, match="unknown clock-decoding form 'bonus'"):
        TrainConfig(recipe="clock", clock_decode=1.0, clock_decode_form="bonus")
    with pytest.raises(CpgbenchError, match="form 'gain' needs the term"):  # a form without its term does nothing
        TrainConfig(recipe="clock", clock_decode_form="gain")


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
    assert ck["config_changes"] == [{"timesteps": 128, "field": "timesteps", "from": 128, "to": 256},
                                    {"timesteps": 128, "field": "clock_decode", "from": 0.0, "to": 1.0}]
    assert any(k.startswith("clock_decoder.") for k in ck["model"]) and ck["config"]["clock_decode"] == 1.0
    # and off again: the decoder is dropped, both changes recorded
    train(replace(on, clock_decode=0.0, timesteps=384), str(tmp_path / "off"), resume=True, progress=False,
          change=("clock_decode",))
    ck = torch.load(tmp_path / "off" / "checkpoint.pt", weights_only=True)
    decode = [c for c in ck["config_changes"] if c["field"] == "clock_decode"]
    assert [c["to"] for c in decode] == [1.0, 0.0] and decode[1]["timesteps"] == 256
    assert not any(k.startswith("clock_decoder.") for k in ck["model"])


@pytest.mark.slow
def test_the_gain_form_is_paid_logged_fitted_and_switched_on_at_a_resume(tmp_path):
    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, oscillator="angular", clock_decode=1.0,
                      clock_decode_form="gain", warmup_start=0.0, warmup_end=0.0, timesteps=2 * 128, **TINY)
    train(cfg, str(tmp_path / "gain"), progress=False)
    rows = list(csv.DictReader(open(tmp_path / "gain" / "progress.csv")))
    dec, base, err, intr = ([float(r[k]) for r in rows] for k in ("decode_error", "decode_base_error",
                                                                   "tracking_error", "intrinsic"))
    assert all(0 < x <= DECODE_CLIP for x in dec + base)
    # no ramp, beta 1, coefficient 1: each step pays the tracking error and is paid the gain
    assert intr == pytest.approx([b - x - e for e, x, b in zip(err, dec, base)], rel=1e-6)
    ck = torch.load(tmp_path / "gain" / "checkpoint.pt", weights_only=True)
    init = build_agent(cfg).state_dict()
    assert any(not torch.equal(ck["model"][k], init[k]) for k in init if k.startswith("omega_decoder."))
    # a penalty-form run switched to the gain form: the omega decoder is added, the change recorded
    pen = replace(cfg, clock_decode_form="penalty", timesteps=128)
    train(pen, str(tmp_path / "switch"), progress=False)
    row = next(csv.DictReader(open(tmp_path / "switch" / "progress.csv")))
    assert row["decode_base_error"] == "nan"
    train(cfg, str(tmp_path / "switch"), resume=True, progress=False, change=("clock_decode_form",))
    ck = torch.load(tmp_path / "switch" / "checkpoint.pt", weights_only=True)
    assert ck["config_changes"] == [{"timesteps": 128, "field": "timesteps", "from": 128, "to": 256},
                                    {"timesteps": 128, "field": "clock_decode_form", "from": "penalty", "to": "gain"}]
    assert any(k.startswith("omega_decoder.") for k in ck["model"])
