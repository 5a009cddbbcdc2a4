"""Checkpoints: one ``torch.save`` dict of tensors and plain data, loaded with ``weights_only=True``."""

from __future__ import annotations

import os

import torch

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError
from cpgbench.io import atomic_path
from cpgbench.robots import CONTROL_DT
from learned.config import TrainConfig
from learned.extensions import Extension, make_extensions
from learned.model import Agent

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# what a shipped copy keeps: no optimizer or RNG state (a zoo policy is for evaluation, not for resuming)
EXPORTED_KEYS = ("model", "normalizer", "config", "update", "timesteps", "wall_s", "ep_stats", "provenance",
                 "config_changes")


def build_agent(cfg: TrainConfig, extensions: list[Extension] | None = None) -> Agent:
    """The agent a config describes, with the modules of its extensions (``extensions``, default
    :func:`learned.extensions.make_extensions`) attached."""
    spec = robot_spec(cfg.env_id)
    lo, hi = cfg.omega_bounds
    agent = Agent(spec.obs_dim, spec.action_dim, cfg.variant, CONTROL_DT, cfg.oscillator, cfg.r0,
                  omega_center=(lo + hi) / 2, omega_half=max((hi - lo) / 2, 1.0), hidden=cfg.hidden,
                  value_hidden=cfg.value_hidden, policy_omega_fixed=cfg.policy_omega_fixed)
    for ext in make_extensions(cfg) if extensions is None else extensions:
        ext.attach(agent)
    return agent


class DamagedCheckpoint(CpgbenchError):
    """A checkpoint file that cannot be read back (cut short, overwritten, not a checkpoint)."""


def save_checkpoint(path: str, data: dict) -> None:
    """Written under a unique temporary name, flushed and renamed (:func:`cpgbench.io.atomic_path`)."""
    with atomic_path(path) as tmp:
        torch.save(data, tmp)


def load_checkpoint(path: str, expect: TrainConfig | None = None, env_id: str | None = None,
                    variant: str | None = None) -> dict:
    """Load safely (``weights_only=True``), its config migrated to the current version
    (:meth:`TrainConfig.from_stored`, as ``ck["config_obj"]``); one-line errors for a missing file, a
    non-checkpoint (no ``config``, ``model`` or ``normalizer`` mapping), a config without ``env_id`` or
    ``variant`` (what the weights are for is never a default), a field of the wrong type, a removed option, or a
    mismatched env/variant/config (``expect``: a resume's config, which may differ in ``timesteps``, ``workers``
    and the phase-lock term's later coefficient only, :func:`_kept_by_resume`; the trainer checks those)."""
    if not os.path.exists(path):
        raise CpgbenchError(f"checkpoint not found: {path}")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a bad file
        raise DamagedCheckpoint(f"{path} is not a loadable checkpoint ({type(exc).__name__})") from None
    if not isinstance(ck, dict):
        raise CpgbenchError(f"{path} is not a cpgbench checkpoint (no config/model)")
    lacks = [k for k in ("config", "model", "normalizer") if k not in ck]
    if lacks:
        raise CpgbenchError(f"{path} is not a cpgbench checkpoint (no {' and no '.join(lacks)})")
    for key in ("config", "model", "normalizer"):
        if not isinstance(ck[key], dict):
            raise CpgbenchError(f"{path}: its {key} must be a mapping, got {type(ck[key]).__name__}")
    for key in ("env_id", "variant"):  # what the weights are for: never a default
        if key not in ck["config"]:
            raise CpgbenchError(f"{path}: its config has no {key}; a checkpoint must name its robot and variant "
                                "(no default is assumed)")
    try:
        cfg = TrainConfig.from_stored(ck["config"])
    except CpgbenchError as exc:
        raise CpgbenchError(f"{path}: {exc}") from None
    if env_id is not None and cfg.env_id != env_id:
        raise CpgbenchError(f"{path} was trained on {cfg.env_id}, not {env_id}")
    if variant is not None and cfg.variant != variant:
        raise CpgbenchError(f"{path} is a {cfg.variant} checkpoint, not {variant}")
    if expect is not None:
        a, b = _kept_by_resume(cfg.to_dict()), _kept_by_resume(expect.to_dict())
        diff = [k for k in a if a[k] != b.get(k)]
        if diff:
            raise CpgbenchError(f"{path} was trained with different settings ({', '.join(diff)}); "
                                "resume with the same options")
    ck["config_obj"] = cfg
    return ck


def _kept_by_resume(d: dict) -> dict:
    """A config's dict without what a resume may change: the budget, the worker count, and the phase-lock term's
    later coefficient (``until``, ``then``)."""
    d = {k: v for k, v in d.items() if k not in ("timesteps", "workers")}
    if isinstance(d.get("phase_lock"), dict):
        d["phase_lock"] = {k: v for k, v in d["phase_lock"].items() if k not in ("until", "then")}
    return d


def repo_relative(path: str) -> str:
    """``path`` relative to the repository root where it lies inside it, else its base name (a shipped file
    names no machine's directories)."""
    full = os.path.abspath(path)
    rel = os.path.relpath(full, REPO_ROOT)
    return os.path.basename(full) if rel.startswith(os.pardir) else rel


def export_checkpoint(src: str, dst: str) -> dict:
    """A shippable copy of a checkpoint (:data:`EXPORTED_KEYS`): its config in the current version's format, and
    no absolute paths (its source named by :func:`repo_relative`)."""
    ck = load_checkpoint(src)
    keep = {k: v for k, v in ck.items() if k in EXPORTED_KEYS}
    keep["config"] = ck["config_obj"].to_dict()
    if "provenance" in keep:  # the command line that trained it, its paths inside the repository made relative
        prov = dict(keep["provenance"])
        if isinstance(prov.get("command"), str):
            prov["command"] = prov["command"].replace(REPO_ROOT + os.sep, "")
        keep["provenance"] = prov
    keep["exported_from"] = repo_relative(src)
    save_checkpoint(dst, keep)
    return keep
