"""Shared bits of the thin command-line scripts: one-line errors instead of tracebacks."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

from cpgbench.errors import CpgbenchError


def run(main: Callable[[], object]) -> None:
    """Call ``main``; a :class:`CpgbenchError` (bad input) prints ``error: ...`` on one line and exits 2."""
    try:
        main()
    except CpgbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)


def load_controller(kind: str, path: str | None, env_id: str | None = None, **kwargs):
    """``cpg`` (a cpg.json) or ``learned`` (a checkpoint.pt), with one-line errors."""
    if not path:
        raise CpgbenchError(f"--controller {kind} needs {'--cpg FILE' if kind == 'cpg' else '--checkpoint FILE'}")
    if kind == "cpg":
        from baselines.cpg import load_cpg

        return load_cpg(path, env_id)
    from learned.policy import LearnedController

    return LearnedController(path, env_id=env_id, **kwargs)


def checkpoint_labels(checkpoints: list[str], labels: list[str] | None,
                      groups: list[str] | None) -> list[str]:
    """One label per checkpoint (default: its folder's name); a one-line error when ``labels`` or ``groups``
    (``None``: not given) do not match the checkpoints one for one."""
    labels = labels or [os.path.basename(os.path.dirname(os.path.abspath(p))) for p in checkpoints]
    if len(labels) != len(checkpoints):
        raise CpgbenchError(f"{len(labels)} labels for {len(checkpoints)} checkpoints")
    if groups is not None and len(groups) != len(checkpoints):
        raise CpgbenchError(f"{len(groups)} groups for {len(checkpoints)} checkpoints")
    return labels


def default_omegas() -> list[float]:
    return [10.0 + 2.5 * i for i in range(7)]


def progress_bar(total: int, desc: str):
    """A tqdm bar and a callback for the executors' ``progress`` hook."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="ep")

    def cb(_i, rec):
        bar.update(1)
        bar.set_postfix(omega=rec["omega"], progress=f"{rec['progress_return']:.0f}")

    return bar, cb
