"""One evaluator episode as a video: a camera that follows the torso, one frame after the reset and one after
every control step (an episode of N steps that does not fall gives N + 1 frames).

The episode is :func:`cpgbench.evaluator.run_episode`'s, with the same reset, controller and env settings as
every evaluation. The .mp4 plays in real time (1 / 0.0165 s = 60.6 frames/s, H.264 through imageio-ffmpeg); a
.gif shows each frame for 20 ms (0.83x real time: GIF delays are whole hundredths of a second, and viewers slow
down anything shorter than 2; Pillow merges identical consecutive frames into one longer frame). The file is
written under a unique temporary name beside its destination and moved there when complete.
"""

from __future__ import annotations

import os
import tempfile

from cpgbench.errors import CpgbenchError, check_omega

FORMATS = (".mp4", ".gif")
GIF_FRAME_MS = 20


def check_video_path(path: str, force: bool = False, flag: str = "--out") -> str:
    """The video's extension (lower case), or a one-line error for an unknown one, a folder or an existing
    file (unless ``force``)."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise CpgbenchError(f"{flag} {path}: unknown video format {ext or '(no extension)'!r}; "
                            f"use one of {', '.join(FORMATS)}")
    if os.path.isdir(path):
        raise CpgbenchError(f"{flag} {path} is a folder")
    if os.path.exists(path) and not force:
        raise CpgbenchError(f"{path} exists; pass --force to overwrite it")
    return ext


def open_writer(path: str, ext: str, fps: float):
    import imageio.v2 as imageio

    if ext == ".mp4":  # 320x240 frames are whole 16-pixel blocks, so none is resized
        return imageio.get_writer(path, format="FFMPEG", fps=fps, codec="libx264", quality=7,
                                  pixelformat="yuv420p", macro_block_size=16)
    return imageio.get_writer(path, format="GIF", mode="I", duration=GIF_FRAME_MS, loop=0)


def record_episode(controller, omega: float, path: str, steps: int = 1000, reset_seed: int = 0,
                   force: bool = False, progress: bool = True) -> dict:
    """Record one episode of ``controller`` at ``omega`` into ``path`` (.mp4 or .gif); returns the evaluator's
    record with ``frames`` (the count) and ``frame_shape`` (height, width, channels) added."""
    from cpgbench.evaluator import grid_tasks, run_episode
    from cpgbench.robots import CONTROL_DT

    ext = check_video_path(path, force)
    check_omega(omega)
    if steps < 1:
        raise CpgbenchError(f"--steps must be >= 1, got {steps}")
    (task,) = grid_tasks(controller, [omega], [reset_seed], steps, env_overrides=({"render_mode": "rgb_array"},))
    out_dir = os.path.dirname(os.path.abspath(path))
    os.makedirs(out_dir, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=ext, prefix=".video-", dir=out_dir)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's file is private; the video gets the usual permissions
    shapes = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps + 1, desc=f"video {controller.name} omega={omega:g}", unit="frame")

    def on_step(env):  # the evaluator's per-step hook: render, write, count
        frame = env.render()
        writer.append_data(frame)
        shapes.append(frame.shape)
        if bar is not None:
            bar.update(1)

    try:
        writer = open_writer(tmp, ext, 1.0 / CONTROL_DT)
        try:
            rec = run_episode(task, on_step=on_step)
        finally:
            if bar is not None:
                bar.close()
            writer.close()
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return {**rec, "frames": len(shapes), "frame_shape": tuple(shapes[0])}
