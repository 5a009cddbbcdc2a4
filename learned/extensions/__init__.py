"""Optional terms beside a recipe's own, reached through :class:`learned.extensions.base.Extension`'s hooks."""

from __future__ import annotations

from learned.extensions.base import Extension, Step
from learned.extensions.clock_decode import ClockDecode, ClockDecodeConfig
from learned.extensions.mirror import Mirror, MirrorConfig
from learned.extensions.phase_lock import PhaseLock, PhaseLockConfig

# every extension's progress.csv columns, in log order
COLUMNS = ClockDecode.columns + Mirror.columns + PhaseLock.columns


def make_extensions(cfg) -> list[Extension]:
    """The extensions a training config (:class:`learned.config.TrainConfig`) switches on, in a fixed order."""
    out: list[Extension] = [ClockDecode(cfg.clock_decode)] if cfg.clock_decode is not None else []
    if cfg.mirror is not None:
        out.append(Mirror(cfg.mirror))
    if cfg.phase_lock is not None:
        out.append(PhaseLock(cfg.phase_lock, cfg.env_id))
    return out


__all__ = ["COLUMNS", "ClockDecode", "ClockDecodeConfig", "Extension", "Mirror", "MirrorConfig", "PhaseLock",
           "PhaseLockConfig", "Step",
           "make_extensions"]
