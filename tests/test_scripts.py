"""The command-line scripts, end to end on tiny settings: their files, their columns, their one-line errors."""

import csv
import json
import os
import shutil

import imageio.v2 as imageio
import pytest
from clirun import run_script

from baselines.optimize import OptimizeConfig, optimize
from learned.config import TrainConfig
from learned.trainer import train

ROOT = os.path.join(os.path.dirname(__file__), "..")
pytestmark = pytest.mark.slow


def script(name, *args, ok=True):
    p = run_script(name, *args)
    if ok:
        assert p.returncode == 0, p.stderr[-2000:]
    return p


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    cfg = OptimizeConfig(omegas=(10.0, 25.0), reset_seeds=(0,), steps=30, popsize=2, generations=1)
    optimize(cfg, str(d / "cpg"), workers=0, executor_kind="serial", progress=False)
    tcfg = TrainConfig(variant="cvae", timesteps=128, num_envs=2, n_steps=64, minibatches=4, epochs=1, workers=0)
    train(tcfg, str(d / "cvae"), progress=False)
    return d


def header(path):
    with open(path) as f:
        return next(csv.reader(f))


def test_evaluate_writes_csv_plot_and_gait_diagrams(tiny, tmp_path):
    script("evaluate.py", "--controller", "cpg", "--cpg", tiny / "cpg" / "cpg.json", "--omegas", 10, 17.5,
           "--seeds", 1, "--steps", 200, "--workers", 0, "--out", tmp_path, "--video", "--video-omega", 17.5,
           "--video-steps", 3)
    assert len(imageio.mimread(tmp_path / "video_cpg-thesis_omega17.5.mp4", memtest=False)) == 4
    p = script("evaluate.py", "--controller", "cpg", "--cpg", tiny / "cpg" / "cpg.json", "--omegas", 40, "--seeds", 1,
               "--steps", 20, "--workers", 0, "--out", tmp_path / "far")
    assert "warning: omega 40 lies outside what cpg-thesis was trained / optimized on" in p.stderr
    cols = header(tmp_path / "eval.csv")
    for c in ("omega", "cycle_omega", "observed_omega", "progress_return", "mean_abs_torque", "fell",
              "trained_omega", "extrapolated"):
        assert c in cols
    for f in ("frequency.png", "gait_omega10.png", "gait_omega17.5.png", "summary.json"):
        assert (tmp_path / f).exists()


def test_gain_sensitivity_quick_with_a_torque_controller(tiny, tmp_path):
    os.makedirs(tmp_path / "an-entry")  # a learned policy is named by its folder, as in the report
    shutil.copy(tiny / "cvae" / "checkpoint.pt", tmp_path / "an-entry" / "checkpoint.pt")
    script("gain_sensitivity.py", "--cpg", tiny / "cpg" / "cpg.json", "--checkpoint",
           tmp_path / "an-entry" / "checkpoint.pt", "--quick", "--workers", 0, "--out", tmp_path)
    cols = header(tmp_path / "sensitivity.csv")
    assert {"position_gain", "gain_scale", "relative_progress", "torque_scale", "torque_limit"} <= set(cols)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert set(s["controllers"]) == {"cpg-thesis", "an-entry"}
    assert (tmp_path / "sensitivity.png").exists()
    p = script("gain_sensitivity.py", "--cpg", tiny / "cpg" / "cpg.json", "--scales", "-1", "--omegas", 10,
               "--seeds", 1, "--steps", 10, "--workers", 0, "--out", tmp_path / "x", ok=False)
    assert p.returncode == 2 and "scales must be positive" in p.stderr and "Traceback" not in p.stderr


def test_report_and_plots(tiny, tmp_path):
    p = script("report.py", "--cpgs", tiny / "cpg" / "cpg.json", "--checkpoints", tiny / "cvae" / "checkpoint.pt",
               "--omegas", 10, 25, "--seeds", 2, "--steps", 120, "--workers", 0, "--out", tmp_path / "rep",
               "--video", "--video-steps", 5)
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert set(rep["controllers"]) == {"cpg-thesis", "cvae"}
    assert (tmp_path / "rep" / "report.md").read_text().count("| 10.0 |") == 2
    for name in ("cpg-thesis", "cvae"):  # the middle omega of (10, 25) is 10; 5 steps + the reset frame
        video = tmp_path / "rep" / f"video_{name}_omega10.mp4"
        assert f"wrote {video}" in p.stdout and len(imageio.mimread(video, memtest=False)) == 6
    script("plot_vector_field.py", "--out", tmp_path / "vf")
    assert (tmp_path / "vf" / "vector_field.png").exists() and (tmp_path / "vf" / "omega_alpha.png").exists()
    script("plot_encoded_states.py", "--checkpoint", tiny / "cvae" / "checkpoint.pt", "--omega", 15, "--steps", 60,
           "--out", tmp_path / "es")
    m = json.loads((tmp_path / "es" / "encoded_states_omega15.json").read_text())
    assert len(m["mean_rel_radius_error"]) == 14 and len(m["angular_velocity"]) == 14


def test_select_checkpoint_checks_candidates_chooses_and_checks_the_choice_on_heldout_seeds(tiny, tmp_path):
    # candidates: the tiny run (does nothing) and the shipped fixed-25 policy; on 150-step episodes with the
    # walking bar at 0 the shipped one passes the other bars, so it is chosen and checked on reset seed 1
    zoo = os.path.join(ROOT, "zoo", "ant-cvae-clock-fixed25", "checkpoint.pt")
    args = ["select_checkpoint.py", "--checkpoints", tiny / "cvae" / "checkpoint.pt", zoo, "--name", "t",
            "--omegas", 10, 25, "--seeds", 1, "--steps", 150, "--min-progress", 0, "--workers", 0, "--out", tmp_path]
    # first the candidates alone (as while a run still trains), then the choice, reusing them
    script(*args, "--candidates-only")
    assert sorted(os.listdir(tmp_path / "candidates")) == ["t-0.000M.json", "t-1.499M.json"]
    assert not (tmp_path / "selection.json").exists()
    # a damaged cache file is only a cache: that candidate is checked again, with a warning
    good = (tmp_path / "candidates" / "t-0.000M.json").read_text()
    (tmp_path / "candidates" / "t-0.000M.json").write_text(good[: len(good) // 2])
    # two selection stages: only the candidate that passed reset seed 0 is checked on reset seed 1
    p = script(*args, "--resume", "--stages", 2)
    assert p.stdout.count("reused") == 1 and "t-0.000M.json is damaged" in p.stderr  # the intact one reused
    assert json.loads((tmp_path / "candidates" / "t-0.000M.json").read_text()) == json.loads(good)
    sel = json.loads((tmp_path / "selection.json").read_text())
    assert [c["label"] for c in sel["candidates"]] == ["t-0.000M", "t-1.499M"]  # sorted by training steps
    assert [c["stage_passes"] for c in sel["candidates"]] == [[False, None], [True, True]]
    assert [c["passes"] for c in sel["candidates"]] == [False, True]
    assert sel["selection_reset_seeds"] == [0, 1] and sel["heldout_reset_seeds"] == [2]
    assert sel["chosen"] == "t-1.499M" and os.path.exists(tmp_path / "candidates" / "t-1.499M-r1.json")
    assert not os.path.exists(tmp_path / "candidates" / "t-0.000M-r1.json")
    assert sel["heldout"]["label"] == "t-1.499M-ho" and sel["heldout"]["first_seed"] == 2
    assert sel["passes_heldout"] == sel["heldout"]["passes"]
    assert sel["configs"]["t-1.499M"]["policy_omega_fixed"] == 25.0 and set(sel["configs"]) == {"t-0.000M", "t-1.499M"}
    held = json.loads((tmp_path / "heldout.json").read_text())["runs"][0]
    assert {r["seed"] for r in csv.DictReader(open(tmp_path / "eval_t-1.499M-ho.csv"))} == {"2"}
    assert held["label"] == "t-1.499M-ho"
    for f in ("selection.md", "selection.png", "check.json", "candidates/t-0.000M.json"):
        assert (tmp_path / f).exists()
    # a cached row made by other checking code (here: a stored fingerprint that is not this code's) is checked again
    stale = json.loads((tmp_path / "candidates" / "t-1.499M.json").read_text())
    (tmp_path / "candidates" / "t-1.499M.json").write_text(json.dumps({**stale, "checker": "0" * 64}))
    p = script(*args, "--resume", "--candidates-only")
    assert "t-0.000M: reused" in p.stdout and "t-1.499M: reused" not in p.stdout and "checking again" in p.stdout
    assert json.loads((tmp_path / "candidates" / "t-1.499M.json").read_text())["checker"] == stale["checker"]


@pytest.mark.parametrize("args, message", [
    (["evaluate.py", "--controller", "cpg", "--cpg", "{tmp}/nope/cpg.json", "--out", "{tmp}/x"], "CPG file not found"),
    (["evaluate.py", "--controller", "learned", "--checkpoint", "{tmp}/nope.pt", "--out", "{tmp}/x"],
     "checkpoint not found"),
    (["train_learned.py", "--env", "Nope-v0"], "unknown env"),
    (["train_learned.py", "--omegas"], "omega list is empty"),
    (["train_learned.py", "--omegas", "-3"], "omega must be a positive"),
    (["optimize_cpg.py", "--position-gain", "-1"], "position_gain must be > 0"),
    (["optimize_cpg.py", "--omegas"], "omega list is empty"),
    (["optimize_cpg.py", "--resume", "--out", "{tmp}/definitely-not-a-run"], "no optimizer state"),
    (["check_runs.py", "--checkpoints", "{tmp}/nope.pt", "--out", "{tmp}/x"], "checkpoint not found"),
    (["check_runs.py", "--checkpoints", "{tmp}/a.pt", "{tmp}/b.pt", "--label", "a", "--out", "{tmp}/x"],
     "1 labels for 2 checkpoints"),
    (["check_runs.py", "--checkpoints", "{tmp}/a.pt", "{tmp}/b.pt", "--group", "g", "--out", "{tmp}/x"],
     "1 groups for 2 checkpoints"),
    (["train_learned.py", "--warmup", "0.5", "2"], "warmup fractions"),
    (["train_learned.py", "--recipe", "thesis", "--clock-decode", "1", "--out", "{tmp}/x"],
     "clock-decoding term needs the clock recipe"),
    (["train_learned.py", "--keep-every", "15", "--out", "{tmp}/x"], "multiple of --checkpoint-every"),
    (["train_learned.py", "--keep-every", "15", "--train-seeds", "0", "1", "--out", "{tmp}/x"],
     "multiple of --checkpoint-every"),
    (["select_checkpoint.py", "--checkpoints", "{tmp}/a.pt", "--stages", "1", "--heldout-first-seed", "1",
      "--out", "{tmp}/x"], "overlaps the selection reset seeds 0-1"),
    (["select_checkpoint.py", "--checkpoints", "{tmp}/a.pt", "--heldout-first-seed", "3", "--out", "{tmp}/x"],
     "overlaps the selection reset seeds 0-3"),  # two stages by default
    (["select_checkpoint.py", "--run", "{tmp}/nope", "--out", "{tmp}/x"], "kept no checkpoints"),
    (["report.py", "--out", "{tmp}/x"], "give at least one --cpgs FILE or --checkpoints FILE"),
    (["evaluate.py", "--controller", "cpg", "--cpg", "{tmp}/a.json", "--video", "--video-steps", "0",
      "--out", "{tmp}/x"], "--video-steps must be >= 1"),
    (["select_checkpoint.py", "--checkpoints", "{tmp}/a.pt", "--stages", "2", "--heldout-first-seed", "3",
      "--out", "{tmp}/x"], "overlaps the selection reset seeds 0-3"),
    (["select_checkpoint.py", "--checkpoints", "{tmp}/nope.pt", "--out", "{tmp}/x"], "checkpoint not found"),
])
def test_bad_input_gets_one_line_errors(args, message, tmp_path):
    p = script(*(a.replace("{tmp}", str(tmp_path)) for a in args), ok=False)
    assert p.returncode == 2, p.stderr
    assert message in p.stderr and "Traceback" not in p.stderr
    assert len([ln for ln in p.stderr.splitlines() if ln.startswith("error:")]) == 1


def test_train_learned_mlp_with_the_default_recipe(tmp_path):
    """The scripts' default recipe is the clock; the MLP has no representation model and trains as plain PPO."""
    import torch

    script("train_learned.py", "--variant", "mlp", "--timesteps", 128, "--num-envs", 2, "--n-steps", 64,
           "--workers", 0, "--out", tmp_path)
    cfg = torch.load(tmp_path / "checkpoint.pt", weights_only=True)["config"]
    assert (cfg["variant"], cfg["recipe"]) == ("mlp", "thesis")
    assert not (tmp_path / "checkpoints").exists()  # the preset keeps checkpoints for the representation family


def test_ship_policy_ships_the_last_or_a_kept_checkpoint(tmp_path):
    import torch

    run_dir = tmp_path / "run"
    script("train_learned.py", "--variant", "mlp", "--timesteps", 256, "--num-envs", 2, "--n-steps", 64,
           "--checkpoint-every", 1, "--keep-every", 1, "--workers", 0, "--out", run_dir)
    script("ship_policy.py", "--run", run_dir, "--name", "last", "--zoo", tmp_path / "zoo")
    script("ship_policy.py", "--run", run_dir, "--checkpoint", run_dir / "checkpoints" / "step-000000128.pt",
           "--name", "kept", "--zoo", tmp_path / "zoo")
    for name, steps in (("last", 256), ("kept", 128)):
        prov = json.loads((tmp_path / "zoo" / name / "provenance.json").read_text())
        ck = torch.load(tmp_path / "zoo" / name / "checkpoint.pt", weights_only=True)
        assert prov["timesteps"] == ck["timesteps"] == steps and "optimizer" not in ck
        assert (tmp_path / "zoo" / name / "config.json").exists()
    p = script("ship_policy.py", "--run", run_dir, "--checkpoint", tmp_path / "nope.pt", "--name", "x",
               "--zoo", tmp_path / "zoo", ok=False)
    assert p.returncode == 2 and "not found" in p.stderr and "Traceback" not in p.stderr
    # a run stopped before its end has no curve.png: the shipped one is drawn from its progress.csv
    (run_dir / "curve.png").unlink()
    script("ship_policy.py", "--run", run_dir, "--name", "stopped", "--zoo", tmp_path / "zoo")
    assert (tmp_path / "zoo" / "stopped" / "curve.png").stat().st_size > 0
    (run_dir / "progress.csv").unlink()
    p = script("ship_policy.py", "--run", run_dir, "--name", "y", "--zoo", tmp_path / "zoo", ok=False)
    assert p.returncode == 2 and "no progress.csv" in p.stderr and "Traceback" not in p.stderr


def test_train_learned_default_is_the_clock_gain_procedure_over_four_omegas(tmp_path):
    """No --recipe: the clock recipe over p(omega) = {10, 15, 20, 25} with the clock-decoding gain, the CVAE
    policy's encoding at the top trained omega, every third checkpoint kept, and select_checkpoint.py --run takes
    the last kept ones as candidates; the first line names what trains and the form of Eq. 2.1."""
    import torch

    from learned.selection import kept_candidates

    p = script("train_learned.py", "--timesteps", 384, "--num-envs", 2, "--n-steps", 64, "--checkpoint-every", 1,
               "--workers", 0, "--out", tmp_path)
    assert p.stdout.splitlines()[:2] == [
        "PPO + CVAE, recipe clock-gain4 on AntBulletEnv-v0, Eq. 2.1 in its angular form (the cycle turns at omega; "
        "the CPG's default is the thesis form)",
        f"384 steps, p(omega) = {{10, 15, 20, 25}}, seed 0; writing {tmp_path}"]
    cfg = torch.load(tmp_path / "checkpoint.pt", weights_only=True)["config"]
    assert (cfg["recipe"], cfg["omegas"], cfg["policy_omega_fixed"], cfg["warmup_start"], cfg["warmup_end"]) == (
        "clock", (10.0, 15.0, 20.0, 25.0), 25.0, 0.15, 0.45)
    assert cfg["clock_decode"]["coef"] == 1.0
    assert sorted(os.listdir(tmp_path / "checkpoints")) == ["step-000000384.pt"]  # the 3rd update = the last
    assert kept_candidates(str(tmp_path)) == [str(tmp_path / "checkpoints" / "step-000000384.pt")]
