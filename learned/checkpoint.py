"""Checkpoints: one ``torch.save`` dict of tensors and plain data, loaded with ``weights_only=True``."""

from __future__ import annotations

import os

import torch

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError
from learned.config import TrainConfig
from learned.model import Agent

DT = 0.0165


def build_agent(cfg: TrainConfig) -> Agent:
    spec = robot_spec(cfg.env_id)
    lo, hi = cfg.omega_bounds
    return Agent(spec.obs_dim, spec.action_dim, cfg.variant, DT, cfg.oscillator, cfg.r0,
                 omega_center=(lo + hi) / 2, omega_half=max((hi - lo) / 2, 1.0), hidden=cfg.hidden,
                 value_hidden=cfg.value_hidden, policy_input=cfg.policy_input,
                 init_log_std=cfg.init_log_std, clock_decoder=cfg.clock_decode > 0,
                 omega_decoder=cfg.clock_decode > 0 and cfg.clock_decode_form == "gain")


def save_checkpoint(path: str, data: dict) -> None:
    tmp = f"{path}.tmp"
    torch.save(data, tmp)
    os.replace(tmp, path)


# config fields a resume may change (``--resume --change FIELD``): the clock-decoding term and its form, switched
# on for a run that already walks (issue 6, sessions 20-21)
CHANGEABLE = ("clock_decode", "clock_decode_form")


def load_checkpoint(path: str, expect: TrainConfig | None = None, env_id: str | None = None,
                    variant: str | None = None, allow: tuple[str, ...] = ()) -> dict:
    """Load safely; one-line errors for a missing file, a non-checkpoint, or a mismatched env/variant/config
    (``allow``: fields of :data:`CHANGEABLE` that may differ from ``expect``)."""
    if not os.path.exists(path):
        raise CpgbenchError(f"checkpoint not found: {path}")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a bad file
        raise CpgbenchError(f"{path} is not a loadable checkpoint ({type(exc).__name__})") from None
    if not isinstance(ck, dict) or "config" not in ck or "model" not in ck or "normalizer" not in ck:
        raise CpgbenchError(f"{path} is not a cpgbench checkpoint (no config/model)")
    cfg = TrainConfig.from_dict(ck["config"])
    if env_id is not None and cfg.env_id != env_id:
        raise CpgbenchError(f"{path} was trained on {cfg.env_id}, not {env_id}")
    if variant is not None and cfg.variant != variant:
        raise CpgbenchError(f"{path} is a {cfg.variant} checkpoint, not {variant}")
    if expect is not None:
        a, b = cfg.to_dict(), expect.to_dict()
        bad = [k for k in allow if k not in CHANGEABLE]
        if bad:
            raise CpgbenchError(f"a resume cannot change {', '.join(bad)}; it can change {', '.join(CHANGEABLE)}")
        diff = [k for k in a if k not in ("timesteps", "workers", *allow) and a[k] != b.get(k)]
        if diff:
            raise CpgbenchError(f"{path} was trained with different settings ({', '.join(diff)}); "
                                "resume with the same options")
    ck["config_obj"] = cfg
    return ck


def export_checkpoint(src: str, dst: str) -> dict:
    """A shippable copy of a checkpoint: weights, normalization statistics, config, counters, provenance and the
    last beta of an adaptive-beta run, without the optimizer and RNG states (a zoo policy is for evaluation, not
    for resuming)."""
    ck = load_checkpoint(src)
    keep = {k: v for k, v in ck.items() if k in ("model", "normalizer", "config", "update", "timesteps", "wall_s",
                                                 "ep_stats", "beta", "provenance",
                                                 "config_changes")}
    keep["exported_from"] = os.path.abspath(src)
    save_checkpoint(dst, keep)
    return keep
