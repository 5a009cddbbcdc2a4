"""Shared bits of the thin command-line scripts: one-line errors instead of tracebacks, help with defaults, and
the flags every evaluating command shares (docs/design.md lists what each flag name means)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

from cpgbench.errors import CpgbenchError


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Every flag's default shown beside its help; the description kept as written."""


def max_workers() -> int:
    """The most worker processes a command starts: 4 per CPU (more only queue for the same cores)."""
    return 4 * (os.cpu_count() or 1)


def worker_count(text: str) -> int:
    """``--workers``'s type: a whole number >= 0 (0: in the command's own process); the upper bound, which
    depends on ``--executor``, is :class:`CommandParser`'s."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {n}")
    return n


def check_common(a: argparse.Namespace) -> None:
    """The flags every command shares, checked before any compute or write (one-line errors)."""
    from cpgbench.errors import check_omega

    workers = getattr(a, "workers", None)
    if workers is not None and getattr(a, "executor", "local") != "ray" and workers > max_workers():
        raise CpgbenchError(f"--workers {workers} is more than {max_workers()} (4 per CPU of this machine); "
                            "more processes only queue for the same cores")
    for flag in ("seeds", "steps"):
        v = getattr(a, flag, None)
        if v is not None and v < 1:
            raise CpgbenchError(f"--{flag} must be >= 1, got {v}")
    if getattr(a, "omega", None) is not None:
        check_omega(a.omega)
    for w in getattr(a, "omegas", None) or ():
        check_omega(w)


class CommandParser(argparse.ArgumentParser):
    """Every command's parser: help with defaults, and the shared flags checked (:func:`check_common`)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def parse_args(self, args=None, namespace=None):
        a = super().parse_args(args, namespace)
        check_common(a)
        return a

    def error(self, message: str):
        """A flag argparse rejects is a one-line error too (``run`` prints it; ``--help`` shows the usage)."""
        raise CpgbenchError(message)


def run(main: Callable[[list[str] | None], object], argv: list[str] | None = None) -> None:
    """Call ``main(argv)`` (``None``: the command line); a :class:`CpgbenchError` (bad input) prints
    ``error: ...`` on one line and exits 2."""
    from cpgbench.io import set_command

    script = getattr(sys.modules.get(getattr(main, "__module__", "")), "__file__", None) or sys.argv[0]
    prev = set_command([script, *(sys.argv[1:] if argv is None else argv)])  # as `python scripts/NAME.py ...`
    try:
        main(argv)
    except CpgbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except OSError as exc:  # disk full, permissions, a file where a folder belongs: said plainly, in one line
        from cpgbench.io import describe_os_error

        print(f"error: {describe_os_error(exc, exc.filename or 'an output file')}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    finally:
        set_command(prev)


def load_controller(kind: str, path: str | None, env_id: str | None = None, **kwargs):
    """``cpg`` (a cpg.json) or ``learned`` (a checkpoint.pt), with one-line errors."""
    if not path:
        raise CpgbenchError(f"--controller {kind} needs {'--cpg FILE' if kind == 'cpg' else '--checkpoint FILE'}")
    if kind == "cpg":
        from baselines.cpg import load_cpg

        return load_cpg(path, env_id)
    from learned.policy import LearnedController

    return LearnedController(path, env_id=env_id, **kwargs)


def entry_name(path: str) -> str:
    """A learned policy's name in reports and studies: its folder's (zoo/ant-cvae-clock/checkpoint.pt ->
    ant-cvae-clock), since the variant alone (cvae, vae) repeats across entries."""
    return os.path.basename(os.path.dirname(os.path.abspath(path)))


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


def add_episode_flags(ap: argparse.ArgumentParser, omegas: list[float], seeds: int) -> None:
    """The evaluation grid and where it runs, the same flags in every command that evaluates."""
    from cpgbench.executor import EXECUTORS

    ap.add_argument("--omegas", type=float, nargs="*", default=omegas, help="commanded omegas (rad/s)")
    ap.add_argument("--seeds", type=int, default=seeds, help="reset seeds per omega: 0 .. SEEDS-1")
    ap.add_argument("--steps", type=int, default=1000, help="control steps per episode (0.0165 s each)")
    ap.add_argument("--workers", type=worker_count, default=2, help="episode worker processes (0: in this process)")
    ap.add_argument("--executor", choices=EXECUTORS, default="local",
                    help="where the episodes run: in order, on local processes, or on a Ray cluster")


def add_video_flags(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--video", action="store_true",
                    help="also record one episode per controller (reset seed 0) as OUT/video_<name>_omega<W>.mp4")
    ap.add_argument("--video-omega", type=float, default=None,
                    help="the video's omega (default: the middle one of --omegas)")
    ap.add_argument("--video-steps", type=int, default=600, help="the video's control steps")


def check_video_flags(a: argparse.Namespace) -> None:
    """The video flags' one-line errors, before any episode runs."""
    from cpgbench.errors import check_omega

    if a.video and a.video_steps < 1:
        raise CpgbenchError(f"--video-steps must be >= 1, got {a.video_steps}")
    if a.video and a.video_omega is not None:
        check_omega(a.video_omega)


def record_videos(controllers, a: argparse.Namespace, out: str) -> list[str]:
    """With ``--video``: one video per controller into ``out``; the paths written."""
    if not a.video:
        return []
    from cpgbench.video import record_episode

    omegas = sorted(a.omegas)
    w = a.video_omega if a.video_omega is not None else omegas[(len(omegas) - 1) // 2]
    paths = []
    for c in controllers:
        path = os.path.join(out, f"video_{c.name}_omega{w:g}.mp4")
        record_episode(c, w, path, steps=a.video_steps, reset_seed=0, force=True)
        paths.append(path)
    return paths
