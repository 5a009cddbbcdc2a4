"""Optional terms beside a recipe's own, reached through :class:`learned.extensions.base.Extension`'s hooks."""

from __future__ import annotations

from learned.extensions.base import Extension, Step
from learned.extensions.clock_decode import ClockDecode, ClockDecodeConfig
from learned.extensions.mirror import Mirror, MirrorConfig
from learned.extensions.phase_lock import PhaseLock, PhaseLockConfig

# every extension, in a fixed order: its TrainConfig field -> its config class, and how it is built from its config
# and the training config (None in a training config = off)
EXTENSION_CONFIGS = {"clock_decode": ClockDecodeConfig, "mirror": MirrorConfig, "phase_lock": PhaseLockConfig}
_BUILD = {"clock_decode": lambda c, cfg: ClockDecode(c), "mirror": lambda c, cfg: Mirror(c),
          "phase_lock": lambda c, cfg: PhaseLock(c, cfg.env_id)}
# every extension's progress.csv columns, in log order
COLUMNS = ClockDecode.columns + Mirror.columns + PhaseLock.columns


def make_extensions(cfg) -> list[Extension]:
    """The extensions a training config (:class:`learned.config.TrainConfig`) switches on, in a fixed order."""
    return [_BUILD[name](getattr(cfg, name), cfg) for name in EXTENSION_CONFIGS if getattr(cfg, name) is not None]


__all__ = ["COLUMNS", "EXTENSION_CONFIGS", "ClockDecode", "ClockDecodeConfig", "Extension", "Mirror", "MirrorConfig",
           "PhaseLock", "PhaseLockConfig", "Step", "make_extensions"]
