"""scripts/record_video.py and the evaluator's per-step hook it renders frames from."""

import os

import imageio.v2 as imageio
import numpy as np
import pytest
from clirun import run_script

from baselines.cpg import load_cpg
from cpgbench.evaluator import EpisodeTask, run_episode

ROOT = os.path.join(os.path.dirname(__file__), "..")
CPG = os.path.join(ROOT, "zoo", "cpg-angular", "cpg.json")


def record(*args):
    return run_script("record_video", *args)


@pytest.mark.sim
@pytest.mark.parametrize("ext", ["gif", "mp4"])
def test_a_short_video_has_one_frame_after_the_reset_and_one_per_step(tmp_path, ext):
    out = tmp_path / f"cpg.{ext}"
    p = record("--cpg", CPG, "--omega", 20, "--steps", 20, "--reset-seed", 1, "--out", out)
    assert p.returncode == 0, p.stderr[-2000:]
    assert f"wrote {out}: 21 frames of 320x240" in p.stdout
    if ext == "gif":
        frames = imageio.mimread(out)
    else:
        with imageio.get_reader(out) as r:
            assert r.get_meta_data()["fps"] == pytest.approx(1 / 0.0165, abs=0.01)
            frames = list(r.iter_data())
    assert len(frames) == 21 and frames[0].shape == (240, 320, 3) and frames[0].dtype == np.uint8
    assert not np.array_equal(frames[0], frames[-1])  # the robot moved
    assert [f.name for f in tmp_path.iterdir()] == [out.name]  # no temporary file left behind
    again = record("--cpg", CPG, "--omega", 20, "--steps", 5, "--out", out, "--force")
    assert again.returncode == 0, again.stderr[-2000:]
    if ext == "gif":
        assert len(imageio.mimread(out)) == 6
    else:
        with imageio.get_reader(out) as r:
            assert r.count_frames() == 6


def test_bad_extension_and_existing_file_are_one_line_errors(tmp_path):
    p = record("--cpg", CPG, "--omega", 20, "--out", tmp_path / "cpg.avi")
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        f"error: --out {tmp_path / 'cpg.avi'}: unknown video format '.avi'; use one of .mp4, .gif"]
    existing = tmp_path / "old.mp4"
    existing.write_bytes(b"keep me")
    p = record("--cpg", CPG, "--omega", 20, "--out", existing)
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        f"error: {existing} exists; pass --force to overwrite it"]
    assert existing.read_bytes() == b"keep me"
    p = record("--cpg", tmp_path / "nope.json", "--omega", 20, "--out", tmp_path / "x.gif")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "not found" in p.stderr
    p = record("--cpg", CPG, "--omega", -1, "--out", tmp_path / "x.gif")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "omega" in p.stderr
    assert not (tmp_path / "x.gif").exists()


@pytest.mark.sim
def test_rendering_frames_through_the_hook_does_not_change_the_episode():
    ctrl = load_cpg(CPG)
    plain = run_episode(EpisodeTask(ctrl, ctrl.env_id, 20.0, 0, 60))
    frames = []
    rendered = run_episode(EpisodeTask(ctrl, ctrl.env_id, 20.0, 0, 60, {"render_mode": "rgb_array"}),
                           on_step=lambda env: frames.append(env.render()))
    assert len(frames) == 61 and frames[0].shape == (240, 320, 3)
    assert rendered == plain
