"""The research scripts (research/scripts/), end to end on the stored data: their files, their columns, their
one-line errors."""

import csv
import json
import os
import subprocess
import sys

import pytest

RESEARCH = os.path.join(os.path.dirname(__file__), "..")
ROOT = os.path.join(RESEARCH, "..")
GAIN = os.path.join(RESEARCH, "one-gait", "gain-2e6")


def script(name, *args, ok=True):
    p = subprocess.run([sys.executable, os.path.join(RESEARCH, "scripts", name), *map(str, args)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    if ok:
        assert p.returncode == 0, p.stderr[-2000:]
    return p


def test_summarize_selections_tables_runs_arms_and_why_cells_miss_the_walk_bar(tmp_path):
    run = os.path.join(GAIN, "ant-cvae-gain-s13")
    sel = json.load(open(os.path.join(run, "selection.json")))
    script("summarize_selections.py", "--selection", run, "--out", tmp_path / "summary")
    summ = json.loads((tmp_path / "summary.json").read_text())
    assert (summ["passes_heldout"], summ["of"]) == (int(sel["passes_heldout"]), 1)
    # why stage-1 cells miss the walk bar: every stage-1 cell at a walk omega counted once, trained or between
    stage1 = [r for r in json.load(open(os.path.join(run, "check.json")))["runs"] if r["first_seed"] == 0]
    walk, bar = [str(w) for w in stage1[0]["criteria"]["walk_omegas"]], stage1[0]["criteria"]["min_progress"]
    fm = summ["failure_modes"]["ant-cvae-gain-s13"]
    assert fm["trained"]["omegas"] == [10.0, 25.0] and fm["between"]["omegas"] == [15.0, 20.0]
    assert sum(fm[k][g]["cells"] for k in fm for g in ("fails", "walks")) == len(stage1) * len(walk)
    assert sum(fm[k]["walks"]["cells"] for k in fm) == sum(
        r["per_omega"][w]["min_progress"] >= bar and r["per_omega"][w]["falls"] == 0 for r in stage1 for w in walk)
    assert all(sum(fm[k]["fails"]["modes"].values()) == fm[k]["fails"]["cells"] for k in fm)
    assert "Why stage-1 cells miss the walk bar" in (tmp_path / "summary.md").read_text()
    # by arm: the same run under two arm names: each arm 1 run, pooled failure lines, the run's folder named
    script("summarize_selections.py", "--arm", "a", run, "--arm", "b", run, "--out", tmp_path / "arms")
    arms = json.loads((tmp_path / "arms.json").read_text())
    assert set(arms["arms"]) == {"a", "b"} and all(v["of"] == 1 for v in arms["arms"].values())
    assert {"arm a", "arm b"} <= set(arms["failure_modes"]) and len(arms["runs"]) == 2  # names made unique
    assert set(arms["runs"].values()) == {run}
    assert arms["failure_modes"]["arm a"] == arms["failure_modes"]["arm b"] == fm
    # the failure table at chosen checked omegas
    script("summarize_selections.py", "--selection", run, "--omegas", 10, "--out", tmp_path / "w10")
    f10 = json.loads((tmp_path / "w10.json").read_text())["failure_modes"]["ant-cvae-gain-s13"]
    assert f10["trained"]["omegas"] + f10["between"]["omegas"] == [10.0]
    assert sum(f10[k][g]["cells"] for k in f10 for g in ("fails", "walks")) == len(stage1)


def test_curve_peaks_of_stored_curves_are_the_stored_peaks(tmp_path):
    peaks = os.path.join(RESEARCH, "between-trained-omegas", "curve-peaks", "obsclock-std1-anneal.json")
    stored = json.load(open(peaks))
    script("curve_peaks.py", "--runs", *stored["runs"], "--window", 5, "--out", tmp_path / "peaks.json")
    again = json.loads((tmp_path / "peaks.json").read_text())
    assert again["runs"].keys() == stored["runs"].keys()
    for run, r in stored["runs"].items():
        assert again["runs"][run] == pytest.approx(r), run


@pytest.mark.parametrize("args, message", [
    (["summarize_selections.py", "--selection", "{tmp}/nope", "--out", "{tmp}/x"], "no selection.json in {tmp}/nope"),
    (["summarize_selections.py", "--arm", "gain", "--out", "{tmp}/x"], "--arm 'gain' names no folder"),
    (["summarize_selections.py", "--selection", os.path.join(GAIN, "ant-cvae-gain-s13"), "--omegas", "13", "--out",
      "{tmp}/x"], "--omegas 13: not among the checked omegas"),
    (["spectrum.py", "--checkpoint", "{tmp}/nope.pt", "--out", "{tmp}/x"], "checkpoint not found"),
    (["spectrum.py", "--checkpoint", "{tmp}/a.pt", "--steps", "50", "--out", "{tmp}/x"], "--steps >= --skip + 8"),
    (["spectrum.py", "--checkpoint", "{tmp}/a.pt", "--omegas", "0", "--out", "{tmp}/x"], "omega must be a positive"),
    (["spectrum.py", "--checkpoint", "{tmp}/a.pt", "{tmp}/b.pt", "--group", "g", "--out", "{tmp}/x"], "1 groups for 2"),
    (["compare_returns.py", "--runs", "{tmp}/nope", "--reference", "{tmp}/nope2"], "no progress.csv in {tmp}/nope"),
    (["curve_peaks.py", "--runs", "{tmp}/nope"], "no progress.csv at {tmp}/nope"),
    (["summarize_checks.py", "--check", "{tmp}/nope.json", "--run", "a", "--group", "g", "--out", "{tmp}/x"],
     "no check file {tmp}/nope.json"),
    (["summarize_checks.py", "--check", os.path.join(RESEARCH, "explicit-clock", "seed-1-arms", "check.json"),
      "--run", "zz", "--group", "g", "--out", "{tmp}/x"], "runs not in the check files: zz"),
    (["summarize_checks.py", "--check", os.path.join(RESEARCH, "explicit-clock", "seed-1-arms", "check.json"),
      os.path.join(RESEARCH, "explicit-clock", "seed-1-arms", "check.json"), "--run", "clock-s1", "--group", "g",
      "--out", "{tmp}/x"], "run label 'clock-s1' is in both"),
])
def test_bad_input_gets_one_line_errors(args, message, tmp_path):
    p = script(*(a.replace("{tmp}", str(tmp_path)) for a in args), ok=False)
    assert p.returncode == 2, p.stderr
    assert message.replace("{tmp}", str(tmp_path)) in p.stderr and "Traceback" not in p.stderr
    assert len([ln for ln in p.stderr.splitlines() if ln.startswith("error:")]) == 1


@pytest.mark.sim
def test_spectrum_of_the_shipped_default_policy_is_at_the_clock(tmp_path):
    """zoo/ant-cvae-default modulates: at an untrained and a trained omega most of its action power lies at
    cycle_omega and the actions peak there; the script writes its json, csv, md and png, and the command it
    writes beside them reruns verbatim (a group name with a space and a comma stays one argument)."""
    import shlex

    ck = os.path.join(ROOT, "zoo", "ant-cvae-default", "checkpoint.pt")
    script("spectrum.py", "--checkpoint", ck, "--label", "default", "--group", "shipped, default", "--omegas", 15,
           25, "--steps", 500, "--out", tmp_path)
    rows = json.loads((tmp_path / "spectrum.json").read_text())["rows"]
    assert [r["omega"] for r in rows] == [15.0, 25.0]
    for r in rows:
        assert abs(r["action_peak"] - r["cycle_omega"]) < 1.0 and r["action_share_cycle"] > 0.5, r
        assert r["state_share_cycle"] > 0.8, r
        assert r["obs_phase_r2"] > 0.4, r  # its observation is largely a function of the clock's phase
    assert len(list(csv.DictReader(open(tmp_path / "spectrum.csv")))) == 2
    md = (tmp_path / "spectrum.md").read_text()
    assert "| shipped, default | 1 |" in md and (tmp_path / "spectrum.png").exists()
    argv = shlex.split(md.split("`")[1])
    assert argv[argv.index("--group") + 1] == "shipped, default"
    assert json.loads((tmp_path / "spectrum.json").read_text())["command"] == md.split("`")[1].removeprefix("python ")
