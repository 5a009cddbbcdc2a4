#!/usr/bin/env python
"""Record one episode of a CPG (--cpg cpg.json) or a learned policy (--checkpoint checkpoint.pt) at one omega
as an .mp4 or .gif, seen by a camera that follows the robot's torso.

The episode is the evaluator's (:func:`cpgbench.evaluator.run_episode`, the same reset, controller and env
settings as ``scripts/evaluate.py``); one frame after the reset and one after every control step, so an
episode of N steps that does not fall gives N + 1 frames.  The .mp4 plays in real time (1 / 0.0165 s =
60.6 frames/s); a .gif shows each frame for 20 ms (0.83x real time: GIF delays are whole hundredths of a
second, and viewers slow down anything shorter than 2; Pillow merges identical consecutive frames into one
longer frame).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _cli import load_controller, run  # noqa: E402

from cpgbench.errors import CpgbenchError, check_omega  # noqa: E402

FORMATS = (".mp4", ".gif")
GIF_FRAME_MS = 20


def check_out(path: str, force: bool) -> str:
    """The output's extension (lower case), or a one-line error for an unknown one or an existing file."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise CpgbenchError(f"--out {path}: unknown video format {ext or '(no extension)'!r}; "
                            f"use one of {', '.join(FORMATS)}")
    if os.path.isdir(path):
        raise CpgbenchError(f"--out {path} is a folder")
    if os.path.exists(path) and not force:
        raise CpgbenchError(f"{path} exists; pass --force to overwrite it")
    return ext


def open_writer(path: str, ext: str, fps: float):
    import imageio.v2 as imageio

    if ext == ".mp4":  # H.264 via imageio-ffmpeg; 320x240 frames are whole 16-pixel blocks, so none is resized
        return imageio.get_writer(path, format="FFMPEG", fps=fps, codec="libx264", quality=7,
                                  pixelformat="yuv420p", macro_block_size=16)
    return imageio.get_writer(path, format="GIF", mode="I", duration=GIF_FRAME_MS, loop=0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--cpg", help="a cpg.json (baselines/cpg.py)")
    src.add_argument("--checkpoint", help="a learned policy's checkpoint.pt")
    ap.add_argument("--omega", type=float, required=True, help="commanded gait frequency (rad/s)")
    ap.add_argument("--steps", type=int, default=1000, help="control steps (0.0165 s each)")
    ap.add_argument("--seed", type=int, default=0, help="reset seed")
    ap.add_argument("--out", required=True, help="FILE.mp4 or FILE.gif")
    ap.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    a = ap.parse_args()
    ext = check_out(a.out, a.force)

    check_omega(a.omega)
    if a.steps < 1:
        raise CpgbenchError(f"--steps must be >= 1, got {a.steps}")
    ctrl = load_controller("cpg" if a.cpg else "learned", a.cpg or a.checkpoint)
    # the simulator's modules only now: PyBullet prints a banner on import, and the errors above are one line
    from tqdm import tqdm

    from cpgbench.evaluator import grid_tasks, run_episode
    from cpgbench.robots import CONTROL_DT

    (task,) = grid_tasks(ctrl, [a.omega], [a.seed], a.steps, env_overrides=({"render_mode": "rgb_array"},))
    out_dir = os.path.dirname(os.path.abspath(a.out))
    os.makedirs(out_dir, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=ext, prefix=".record_video-", dir=out_dir)  # moved onto --out when done
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's file is private; the video gets the usual permissions
    shapes = []  # one per frame written

    def on_step(env):  # the evaluator's per-step hook: render, write, count
        frame = env.render()
        writer.append_data(frame)
        shapes.append(frame.shape)
        bar.update(1)

    try:
        writer = open_writer(tmp, ext, 1.0 / CONTROL_DT)
        bar = tqdm(total=a.steps + 1, desc=f"record {ctrl.name} omega={a.omega:g}", unit="frame")
        try:
            rec = run_episode(task, on_step=on_step)
        finally:
            bar.close()
            writer.close()
        os.replace(tmp, a.out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    h, w = shapes[0][:2]
    fell = f", fell after {rec['episode_steps']} steps" if rec["fell"] else ""
    print(f"wrote {a.out}: {len(shapes)} frames of {w}x{h}; progress {rec['progress_return']:.1f}, "
          f"distance {rec['distance_x']:.2f} m{fell}")


if __name__ == "__main__":
    run(main)
