#!/usr/bin/env python
"""Record one episode of a CPG (--cpg cpg.json) or a learned policy (--checkpoint checkpoint.pt) at one omega
as an .mp4 or .gif, seen by a camera that follows the robot's torso.

The episode is the evaluator's, with the same reset, controller and env settings as scripts/evaluate.py: one
frame after the reset and one after every control step. The .mp4 plays in real time (60.6 frames/s); a .gif
at 20 ms a frame (cpgbench/video.py says why).
"""

from __future__ import annotations

import argparse

from cpgbench_scripts._cli import CommandParser, HelpFormatter, load_controller, run


def make_parser() -> argparse.ArgumentParser:
    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--cpg", help="a cpg.json (baselines/cpg.py)")
    src.add_argument("--checkpoint", help="a learned policy's checkpoint.pt")
    ap.add_argument("--omega", type=float, required=True, help="commanded gait frequency (rad/s)")
    ap.add_argument("--steps", type=int, default=1000, help="control steps (0.0165 s each)")
    ap.add_argument("--reset-seed", type=int, default=0, help="the episode's reset seed")
    ap.add_argument("--out", required=True, help="the video: FILE.mp4 or FILE.gif")
    ap.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    return ap


def main(argv: list[str] | None = None) -> None:
    from cpgbench.errors import CpgbenchError, check_omega
    from cpgbench.video import check_video_path

    a = make_parser().parse_args(argv)
    check_video_path(a.out, a.force)
    check_omega(a.omega)
    if a.steps < 1:
        raise CpgbenchError(f"--steps must be >= 1, got {a.steps}")
    ctrl = load_controller("cpg" if a.cpg else "learned", a.cpg or a.checkpoint)
    from cpgbench.video import record_episode  # the simulator only now: the errors above stay one line

    rec = record_episode(ctrl, a.omega, a.out, a.steps, a.reset_seed, force=a.force)
    h, w = rec["frame_shape"][:2]
    fell = f", fell after {rec['episode_steps']} steps" if rec["fell"] else ""
    print(f"wrote {a.out}: {rec['frames']} frames of {w}x{h}; progress {rec['progress_return']:.1f}, "
          f"distance {rec['distance_x']:.2f} m{fell}")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
