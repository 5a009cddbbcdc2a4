"""The clock-decoding term (learned/extensions/clock_decode.py): what it measures, and that the trainer pays,
logs, fits, checkpoints and resumes it through the extension's hooks."""

import csv
from dataclasses import replace

import numpy as np
import pytest
import torch

from cpgbench.errors import CpgbenchError
from cpgbench.robots import CONTROL_DT
from learned.checkpoint import build_agent
from learned.clock import advance, project_to_cycle
from learned.config import TrainConfig, table_defaults
from learned.extensions import ClockDecodeConfig, make_extensions
from learned.extensions.clock_decode import DECODE_CLIP, decode_clock, decode_error, decode_gain, decode_omega
from learned.policy import LearnedController
from learned.trainer import train

TINY = dict(num_envs=2, n_steps=64, minibatches=4, epochs=2, workers=0, checkpoint_every=2)
GAIN = dict(variant="cvae", recipe="clock", beta=1.0, oscillator="angular", clock_decode=ClockDecodeConfig(1.0))


def test_decode_error_is_the_capped_mean_square_over_the_observation():
    pred = np.zeros((3, 4))
    target = np.array([[1.0, 1.0, 1.0, 1.0], [2.0, 0.0, 0.0, 0.0], [10.0, 10.0, 0.0, 0.0]])
    np.testing.assert_allclose(decode_error(pred, target), [1.0, 1.0, DECODE_CLIP])


def test_the_gain_is_the_omega_decoders_capped_error_less_the_clock_decoders():
    target = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    pred = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 0.0], [3.0, 3.0]])
    base = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [10.0, 10.0]])
    np.testing.assert_allclose(decode_gain(pred, base, target), [1.0 - 0.5, -1.0, 0.0, 0.0])


def _clock_signals(cfg: TrainConfig, n: int = 1200, d: int = 28):
    """The clock at 25 (22.9 rad/s) over n steps, and observations that are a function of its phase ("locked"),
    that turn at 9 rad/s as a run that walks with one gait does ("other"), and that stand still ("still")."""
    c = project_to_cycle(np.tile([2.4, 0.0], d // 2)[None], cfg.r0)
    clocks = []
    for _ in range(n):
        clocks.append(c[0])
        c = advance(c, np.array([25.0]), CONTROL_DT, cfg.oscillator, cfg.r0)
    clocks = np.array(clocks)
    phase = np.arctan2(clocks[:, 1], clocks[:, 0])
    t = np.arange(n) * CONTROL_DT
    signals = {"locked": np.stack([np.sin(phase + k) * (1 + k % 3) / 2 for k in range(d)], 1),
               "other": np.stack([np.sin(9.0 * t + k) * (1 + k % 3) / 2 for k in range(d)], 1),
               "still": np.tile(np.linspace(-1.0, 1.0, d), (n, 1))}
    return torch.as_tensor(clocks, dtype=torch.float32), signals


def _fit(decode, params, target: np.ndarray) -> np.ndarray:
    """Least squares of a decoder on ``target``, as the extension's loss fits it; returns its prediction."""
    opt = torch.optim.Adam(params, lr=3e-3)
    y = torch.as_tensor(target, dtype=torch.float32)
    for _ in range(400):
        loss = 0.5 * ((decode() - y) ** 2).sum(-1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return decode().numpy()


@pytest.mark.slow
def test_the_gain_pays_for_motion_locked_to_the_clock_and_not_for_standing_still_or_another_frequency():
    """Fitted as the trainer fits them, the clock decoder predicts an observation that is a function of the
    clock's phase and not one that turns at another rate (a gait at ~9 rad/s beside a clock at 22.9 rad/s);
    the gain is about the variance for the first and about 0 for the second and for a constant observation,
    which the clock decoder alone predicts exactly (so that paying its error alone is met by standing still)."""
    torch.manual_seed(0)
    cfg = TrainConfig(**GAIN, hidden=64)
    cc, signals = _clock_signals(cfg)
    w = torch.full((len(cc), 1), 25.0)
    variance = float(signals["locked"].var(0).mean())
    gains, errors = {}, {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small networks: as in training, threads cost more than they give
    try:
        for name, o in signals.items():
            agent = build_agent(cfg)
            pred_c = _fit(lambda a=agent: decode_clock(a, cc, w), agent.clock_decoder.parameters(), o)
            pred_0 = _fit(lambda a=agent: decode_omega(a, w), agent.omega_decoder.parameters(), o)
            gains[name] = float(decode_gain(pred_c, pred_0, o).mean())
            errors[name] = float(decode_error(pred_c, o).mean())
    finally:
        torch.set_num_threads(threads)
    assert errors["locked"] < 0.05 * variance and errors["other"] > 0.7 * float(signals["other"].var(0).mean())
    assert errors["still"] < 0.01 * variance
    assert gains["locked"] > 0.9 * variance
    assert abs(gains["other"]) < 0.3 * variance
    assert abs(gains["still"]) < 0.01 * variance


def test_configs_and_the_preset():
    f = table_defaults("AntBulletEnv-v0", "cvae", "clock-fixed")
    h = table_defaults("AntBulletEnv-v0", "cvae", "clock-gain")
    assert f.clock_decode is None and h.clock_decode == ClockDecodeConfig(coef=1.0)
    assert {k for k in h.to_dict() if h.to_dict()[k] != f.to_dict()[k]} == {"clock_decode"}
    assert table_defaults("AntBulletEnv-v0", "mlp", "clock-gain").clock_decode is None  # plain PPO
    for bad in (dict(recipe="thesis"), dict(variant="mlp", recipe="thesis")):
        with pytest.raises(CpgbenchError, match="clock-decoding term needs the clock recipe"):
            TrainConfig(**{**GAIN, **bad})
    with pytest.raises(CpgbenchError, match="needs beta > 0"):
        TrainConfig(**{**GAIN, "beta": 0.0})
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(CpgbenchError, match="clock decode coefficient must be > 0"):
            ClockDecodeConfig(coef=bad)
    with pytest.raises(CpgbenchError, match="must be a ClockDecodeConfig"):
        TrainConfig(**{**GAIN, "clock_decode": 1.0})
    assert not hasattr(build_agent(f), "clock_decoder") and make_extensions(f) == []
    agent = build_agent(h)
    assert agent.clock_decoder is not None and agent.omega_decoder is not None
    names = [n for n, _ in agent.named_parameters()]
    # the decoders' weights come after the rest (built last: the other weights are drawn as without them)
    assert names.index("clock_decoder.0.weight") > names.index("value_net.0.weight")
    torch.manual_seed(0)
    a = build_agent(f).state_dict()
    torch.manual_seed(0)
    b = build_agent(h).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow
def test_the_gain_form_is_paid_logged_fitted_checkpointed_and_resumed(tmp_path):
    cfg = TrainConfig(**GAIN, warmup_start=0.0, warmup_end=0.0, timesteps=4 * 128, **TINY)
    train(cfg, str(tmp_path / "full"), progress=False)
    rows = list(csv.DictReader(open(tmp_path / "full" / "progress.csv")))
    dec, base, err, intr = ([float(r[k]) for r in rows] for k in ("decode_error", "decode_base_error",
                                                                   "tracking_error", "intrinsic"))
    assert all(0 < x <= DECODE_CLIP for x in dec + base) and all(np.isfinite(float(r["decode_loss"])) for r in rows)
    # no ramp, beta 1, coefficient 1: each step pays the tracking error and is paid the gain
    assert intr == pytest.approx([b - x - e for e, x, b in zip(err, dec, base)], rel=1e-6)
    a = torch.load(tmp_path / "full" / "checkpoint.pt", weights_only=True)
    init = build_agent(cfg).state_dict()  # the fit moves both decoders
    for prefix in ("clock_decoder.", "omega_decoder."):
        assert any(not torch.equal(a["model"][k], init[k]) for k in init if k.startswith(prefix))
    # stopped after 2 updates and resumed: the same weights, decoders included
    train(replace(cfg, timesteps=2 * 128), str(tmp_path / "half"), progress=False)
    train(cfg, str(tmp_path / "half"), resume=True, progress=False)
    b = torch.load(tmp_path / "half" / "checkpoint.pt", weights_only=True)
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    ctrl = LearnedController(str(tmp_path / "full" / "checkpoint.pt"))
    ctrl.reset(15.0, 0)
    assert np.all(np.isfinite(ctrl.act(np.zeros(28))))
    # a resume cannot switch the term on or off
    with pytest.raises(CpgbenchError, match=r"different settings \(clock_decode\)"):
        train(replace(cfg, clock_decode=None), str(tmp_path / "half"), resume=True, progress=False)
    # without the term: no decoder, nothing logged
    train(replace(cfg, clock_decode=None, timesteps=128), str(tmp_path / "off"), progress=False)
    row = next(csv.DictReader(open(tmp_path / "off" / "progress.csv")))
    assert row["decode_error"] == row["decode_loss"] == row["decode_base_error"] == "nan"
    off = torch.load(tmp_path / "off" / "checkpoint.pt", weights_only=True)
    assert not any(k.startswith(("clock_decoder.", "omega_decoder.")) for k in off["model"])
