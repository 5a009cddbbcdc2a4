"""The numbers the research READMEs quote, re-derived from the stored data; and the stored training
configurations checked to be the presets they are said to be.  Run on demand: ``python -m pytest research/tests``
(not part of the product's suite)."""

import csv
import glob
import json
import os

import pytest

from learned.analysis import row_from_json
from learned.selection import choose, clopper_pearson, failure_modes, merge_stages
from learned.trainer import TIMING_COLUMNS

W = (10.0, 15.0, 20.0, 25.0)
RESEARCH = os.path.join(os.path.dirname(__file__), "..")
SELECTIONS = ("checkpoint-selection/one-stage-fixed25", "checkpoint-selection/two-stage-fixed25",
              "checkpoint-selection/default-2e6", "checkpoint-selection/default-3.5m-all",
              "checkpoint-selection/default-3.5m-last6", "one-gait/decode-penalty-from-2e6", "one-gait/gain-2e6",
              "one-gait/gain-3.5m-all", "one-gait/gain-3.5m-last6", "two-value-bound/gain-steering-2e6",
              "two-value-bound/gain-4value-2e6", "default-procedure/fresh-seeds", "default-procedure/continuous",
              "halfcheetah/seeds", "two-value-bound/mirror-2e6")


def _stored_selections(folder: str) -> list[tuple[str, dict]]:
    """(path, selection.json) of each research/FOLDER/*/selection.json."""
    paths = sorted(glob.glob(os.path.join(RESEARCH, folder, "*", "selection.json")))
    return [(p, json.load(open(p))) for p in paths]


def _stage1_rows(folder: str, after: int = 0) -> list[dict]:
    return [row_from_json(r) for f in sorted(glob.glob(os.path.join(RESEARCH, folder, "*", "check.json")))
            for r in json.load(open(f))["runs"] if r["first_seed"] == 0 and r["timesteps"] > after]


def test_every_stored_selection_follows_the_rule():
    """Each stored selection: the rule applied to its stored check rows picks the stored choice, and the held-out
    verdict is the stored held-out check's."""
    n_runs = 0
    for folder in SELECTIONS:
        for p, sel in _stored_selections(folder):
            n_runs += 1
            d = os.path.dirname(p)
            rows = {r["label"]: row_from_json(r) for r in json.load(open(os.path.join(d, "check.json")))["runs"]}
            n = len(sel["selection_reset_seeds"]) // 2
            labels = [c["label"] for c in sel["candidates"]]
            suffix = [""] + [f"-r{2 * k}" for k in range(1, n)]
            i = choose([merge_stages([rows.get(lab + s) for s in suffix]) for lab in labels], W)
            assert sel["chosen"] == (None if i is None else labels[i]), p
            held = json.load(open(os.path.join(d, "heldout.json")))["runs"]
            assert sel["passes_heldout"] == bool(held and held[0]["passes"]), p
            if held:
                assert held[0]["first_seed"] == sel["heldout_reset_seeds"][0] == 2 * n, p
    assert n_runs >= 40


def test_the_gain_form_runs_at_3_5e6_fail_between_the_trained_omegas_by_veering():
    """research/one-gait: of the stage-1 cells at omega 15 and 20 of the 39 candidates past 2e6 steps, 56 miss the
    walk bar; none falls, 45 veer (|net turn| >= pi/2)."""
    rows = _stage1_rows("one-gait/gain-3.5m-all", after=2_000_000)
    f = failure_modes(rows, (15.0, 20.0))
    assert len(rows) == 39 and f["fails"]["cells"] == 56 and f["walks"]["cells"] == 22
    assert f["fails"]["modes"] == {"fell": 0, "veered": 45, "short": 8, "other": 3}
    assert round(f["fails"]["median_abs_turn_rad"], 2) == 2.70 and round(f["walks"]["median_abs_turn_rad"], 2) == 0.45


def test_with_four_trained_omegas_the_gain_form_walks_at_the_untrained_ones():
    """research/two-value-bound: at the untrained omegas 12.5 / 17.5 / 22.5, the stage-1 cells of seeds 9, 10 and
    13 walk in 51 of 54 with a 4-value p(omega), against 29 of 54 with 2 values (18 of the 25 failing veer)."""
    def cells(run):
        files = [os.path.join(RESEARCH, run.format(s), "check.json") for s in (9, 10, 13)]
        rows = [row_from_json(r) for f in files for r in json.load(open(f))["runs"] if r["first_seed"] == 0]
        return failure_modes(rows, (12.5, 17.5, 22.5))

    two = cells("one-gait/gain-2e6/ant-cvae-gain-s{}")
    four = cells("two-value-bound/gain-4value-2e6/ant-cvae4-gain-s{}")
    assert (two["walks"]["cells"], two["fails"]["cells"], two["fails"]["modes"]["veered"]) == (29, 25, 18)
    assert (four["walks"]["cells"], four["fails"]["cells"]) == (51, 3)


def test_the_stored_scoreboard_counts_the_stored_selections():
    """research/two-value-bound/scoreboard.json: each configuration's held-out count and interval are those of the
    selection.json files it names."""
    board = json.load(open(os.path.join(RESEARCH, "two-value-bound", "scoreboard.json")))
    assert "passes_heldout" not in board  # runs of several configurations: counted per configuration only
    assert len(board["arms"]) >= 8
    root = os.path.join(RESEARCH, "..")
    for arm, a in board["arms"].items():
        stored = [json.load(open(os.path.join(root, board["runs"][r], "selection.json")))["passes_heldout"]
                  for r in a["runs"]]
        assert (a["passes_heldout"], a["of"]) == (sum(stored), len(stored)), arm
        assert a["ci95"] == pytest.approx(list(clopper_pearson(sum(stored), len(stored)))), arm
    gain = board["arms"]["clock-gain, 2e6"]
    assert (gain["passes_heldout"], gain["of"]) == (1, 3) and gain["runs"][1].endswith("ant-cvae-gain-s13")
    default = board["arms"]["default, 2e6 (seeds 3-13)"]
    assert (default["passes_heldout"], default["of"]) == (7, 11)  # 7 of 11 seeds
    mirror = board["arms"]["clock-gain + mirror 1, 2e6"]
    assert (mirror["passes_heldout"], mirror["of"]) == (3, 5)
    four = board["arms"]["clock-gain, 4-value p(omega), 2e6"]
    assert (four["passes_heldout"], four["of"]) == (4, 4) and round(four["ci95"][0], 2) == 0.40


def test_clopper_pearson_of_the_default_procedure_is_the_quoted_interval():
    lo, hi = clopper_pearson(7, 11)
    assert (round(lo, 2), round(hi, 2)) == (0.31, 0.89)  # 7 of 11, 95 % interval 31-89 %


# ---------------------------------------------------------------------------------------- stored configs
def _configs(folder: str, min_runs: int = 3, window: bool = True):
    """(path, label, raw config dict) of every candidate of the stored selections research/FOLDER/*; with
    ``window``, each run selected over the default window (6 candidates, two stages)."""
    selections = _stored_selections(folder)
    assert len(selections) >= min_runs, folder
    for p, sel in selections:
        if window:
            assert len(sel["candidates"]) == 6 and sel["stages"] == 2, p
        for label, cfg in sel["configs"].items():
            yield p, label, sel, cfg


def _current(raw: dict, **changes):
    """A stored (version-1) config dict, with ``changes`` applied to the raw fields, as a current TrainConfig."""
    from learned.config import TrainConfig

    return TrainConfig.from_stored({**raw, **changes})


def _preset(stored, recipe: str):
    """What `train_learned.py --recipe RECIPE` gives for the stored config's env, variant, seed and env workers."""
    from learned.config import table_defaults

    return table_defaults(stored.env_id, stored.variant, recipe, seed=stored.seed, workers=stored.workers)


def test_the_earlier_default_procedures_runs_trained_with_the_clock_fixed_preset():
    """checkpoint-selection/default-2e6: trained with what `train_learned.py` gave without options when they ran
    (the clock-fixed preset), up to the seed and the env workers."""
    for p, _, _, raw in _configs("checkpoint-selection/default-2e6"):
        stored = _current(raw)
        assert stored == _preset(stored, "clock-fixed"), p


def test_the_fresh_seeds_trained_with_todays_default():
    """default-procedure/fresh-seeds: trained with what `train_learned.py` gives without options (clock-gain4),
    up to the seed and the env workers."""
    from learned.config import DEFAULT_RECIPE

    found = list(_configs("default-procedure/fresh-seeds", min_runs=3))
    assert found
    for p, _, _, raw in found:
        stored = _current(raw)
        assert stored == _preset(stored, DEFAULT_RECIPE), p


def test_the_runs_switched_to_the_clock_decoding_term_are_the_default_runs():
    """one-gait/decode-penalty-from-2e6: the default runs resumed at 2e6 steps with `--recipe clock-decode
    --timesteps 3500000 --resume --change clock_decode`: every candidate's config is the default's but for the
    budget and the clock-decoding term's penalty form."""
    for p, _, _, raw in _configs("one-gait/decode-penalty-from-2e6"):
        assert (raw["timesteps"], raw["clock_decode"], raw.get("clock_decode_form", "penalty")) == (
            3_500_000, 1.0, "penalty"), p
        stored = _current(raw, timesteps=2_000_000, clock_decode=0.0)
        assert stored == _preset(stored, "clock-fixed"), p


def test_the_gain_form_runs_are_the_clock_gain_preset_from_scratch():
    """one-gait/gain-2e6: `train_learned.py --recipe clock-gain --workers 0 --seed S`."""
    for p, _, _, raw in _configs("one-gait/gain-2e6"):
        stored = _current(raw)
        assert stored == _preset(stored, "clock-gain"), p


def test_the_gain_form_runs_with_steering_practice_are_the_clock_gain_preset_with_a_target_angle():
    """two-value-bound/gain-steering-2e6: `train_learned.py --recipe clock-gain --target-angle 0.785 --workers 0
    --seed S`: the clock-gain preset's config but for the walk target's angle."""
    for p, _, _, raw in _configs("two-value-bound/gain-steering-2e6"):
        assert raw["target_angle"] == 0.785, p
        stored = _current(raw, target_angle=0.0)
        assert stored == _preset(stored, "clock-gain"), p


def test_the_4_value_gain_form_runs_are_the_clock_gain_preset_over_four_omegas():
    """two-value-bound/gain-4value-2e6: `train_learned.py --recipe clock-gain --omegas 10 15 20 25 --workers 0
    --seed S`: the clock-gain preset's config but for p(omega) over four values."""
    import dataclasses

    for p, _, _, raw in _configs("two-value-bound/gain-4value-2e6", min_runs=4):
        stored = _current(raw)
        assert tuple(stored.omegas) == (10.0, 15.0, 20.0, 25.0), p
        assert dataclasses.replace(stored, omegas=(10.0, 25.0)) == _preset(stored, "clock-gain"), p


def test_the_mirror_runs_are_the_default_over_two_omegas_with_the_mirror_term():
    """two-value-bound/mirror-2e6: `train_learned.py --omegas 10 25 --mirror 1 --workers 0 --seed S`: the default
    preset's config but for p(omega) over {10, 25} (the clock-gain preset's) and the mirror term at coefficient 1."""
    import dataclasses

    for p, _, _, raw in _configs("two-value-bound/mirror-2e6", min_runs=1):
        stored = _current(raw)
        assert stored.mirror is not None and stored.mirror.coef == 1.0, p
        assert tuple(stored.omegas) == (10.0, 25.0), p
        assert dataclasses.replace(stored, mirror=None) == _preset(stored, "clock-gain"), p


def _continued(folder: str, recipe: str):
    """The runs resumed from 2e6 to 3.5e6 steps with `--timesteps 3500000 --resume`: each candidate carries the
    budget of its segment (2e6 up to the resume, 3.5e6 after it) and is the preset's config otherwise."""
    budgets = {}
    for p, label, sel, raw in _configs(folder, min_runs=3, window=False):
        steps = next(c["timesteps"] for c in sel["candidates"] if c["label"] == label)
        assert raw["timesteps"] == (2_000_000 if steps <= 2_000_000 else 3_500_000), (p, label)
        budgets.setdefault(p, set()).add(raw["timesteps"])
        stored = _current(raw, timesteps=2_000_000)
        assert stored == _preset(stored, recipe), (p, label)
    assert all(3_500_000 in b for b in budgets.values())


@pytest.mark.parametrize("folder", ["checkpoint-selection/default-3.5m-all", "checkpoint-selection/default-3.5m-last6"])
def test_the_runs_continued_to_3_5e6_steps_are_the_default_runs(folder):
    _continued(folder, "clock-fixed")


@pytest.mark.parametrize("folder", ["one-gait/gain-3.5m-all", "one-gait/gain-3.5m-last6"])
def test_the_gain_form_runs_continued_to_3_5e6_steps_are_the_clock_gain_runs(folder):
    _continued(folder, "clock-gain")


# ------------------------------------------------------------------------------ tables regenerate verbatim
def _stored_tables() -> list[str]:
    """The JSON of every stored table made by a research script that re-evaluates nothing."""
    out = []
    for f in sorted(glob.glob(os.path.join(RESEARCH, "**", "*.json"), recursive=True)):
        if os.path.basename(f) in ("summary.json", "failures.json", "mid.json", "untrained.json", "scoreboard.json"):
            cmd = json.load(open(f)).get("command", "")
            if cmd.startswith(("research/scripts/summarize_selections.py", "research/scripts/summarize_checks.py")):
                out.append(os.path.relpath(f, RESEARCH))
    return out


@pytest.mark.parametrize("table", _stored_tables())
def test_a_stored_table_is_what_its_stored_command_makes_now(table, tmp_path):
    """Each table's command, rerun from the repository root into a temporary folder, writes the same table."""
    import shlex
    import subprocess
    import sys

    root = os.path.join(RESEARCH, "..")
    path = os.path.join(RESEARCH, table)
    argv = shlex.split(json.load(open(path))["command"])
    out = argv.index("--out")
    if argv[0].endswith("summarize_checks.py"):  # --out names a folder (OUT/summary.md)
        argv[out + 1], made = str(tmp_path), str(tmp_path / "summary.md")
    else:  # --out names the files' stem (OUT.md, OUT.json)
        argv[out + 1], made = str(tmp_path / "t"), str(tmp_path / "t.md")
    subprocess.run([sys.executable, *argv], cwd=root, check=True, capture_output=True, timeout=300)
    stored = open(path[: -len(".json")] + ".md").read().split("\n", 1)[1]  # past the `Generated by` line
    assert open(made).read().split("\n", 1)[1] == stored


def test_the_mlp_vs_sb3_comparison_is_reproduced_from_the_stored_progress_files(tmp_path):
    """research/mlp-vs-sb3/compare.json recomputed from the progress.csv files beside it: every seed counted, the
    MLP mean >= 2,200 and no detectable difference from SB3."""
    import subprocess
    import sys

    d = os.path.join(RESEARCH, "mlp-vs-sb3")
    shipped = json.load(open(os.path.join(d, "compare.json")))
    runs = sorted(glob.glob(os.path.join(d, "ant-mlp-s*")))
    ref = sorted(glob.glob(os.path.join(d, "sb3-ppo-s*")))
    assert len(shipped["runs"]["returns"]) == len(runs) >= 2 and len(shipped["reference"]["returns"]) == len(ref)
    out = str(tmp_path / "compare.json")
    subprocess.run([sys.executable, os.path.join(RESEARCH, "scripts", "compare_returns.py"), "--runs", *runs,
                    "--reference", *ref, "--out", out], check=True, capture_output=True, timeout=120)
    again = json.load(open(out))
    for k in ("runs", "reference"):
        assert again[k]["returns"] == pytest.approx(shipped[k]["returns"])
    assert again["runs"]["mean"] >= 2200.0 and again["permutation_p"] > 0.05


def test_the_halfcheetah_default_procedure_passes_on_one_seed_of_three():
    """research/halfcheetah/seeds: 1 of 3 seeds pass held-out (1-91 %); the two that fail are never monotonic; the
    passing seed is the one whose motion the clock came to explain (decode gain at the end 0.27 / 0.12 / 0.03)."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    arm = json.load(open(os.path.join(d, "summary.json")))["arms"]["default-4value"]
    assert (arm["passes_heldout"], arm["of"]) == (1, 3)
    assert [round(100 * x) for x in arm["ci95"]] == [1, 91]
    for s in (2, 3):
        rows = json.load(open(os.path.join(d, f"hc-cvae-gain4-s{s}", "check.json")))["runs"]
        assert len(rows) == 6 and not any(r["tracking"]["monotonic"] for r in rows)
    runs = json.load(open(os.path.join(d, "order.json")))["runs"]
    end = [runs[f"hc-cvae-gain4-s{s}"]["windows"][-1]["decode_gain"] for s in (1, 2, 3)]
    assert [round(x, 2) for x in end] == [0.27, 0.12, 0.03]
    early = json.load(open(os.path.join(d, "summary.json")))["arms"]["early-ramp"]
    assert (early["passes_heldout"], early["of"]) == (1, 3)


def test_the_passing_halfcheetah_runs_walk_and_follow_the_clock_at_every_checked_omega_held_out():
    """research/halfcheetah/seeds/README.md's table of the passing runs: held-out worst case >= 500 at every omega
    10-25 (step 2.5; 12.5, 17.5, 22.5 trained by no run) and the gait within 2 % of the cycle."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    quoted = {"hc-cvae-gain4-s1": [1393, 1389, 1544, 1626, 1517, 1396, 1245],
              "hc-cvae-early-s3": [1690, 1688, 1864, 1593, 1527, 1088, 862]}
    for run, worst in quoted.items():
        sel = json.load(open(os.path.join(d, run, "selection.json")))
        held = json.load(open(os.path.join(d, run, "heldout.json")))["runs"][0]
        assert sel["passes_heldout"] and held["first_seed"] == 4
        per = held["per_omega"]
        assert [float(w) for w in per] == [10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0]
        assert [round(v["min_progress"]) for v in per.values()] == worst and min(worst) >= 500
        assert all(abs(v["observed_omega"] / v["cycle_omega"] - 1) < 0.02 for v in per.values())


def test_the_halfcheetah_slips_are_those_of_the_stored_episodes_and_the_early_ramp_fails_at_the_top():
    """research/halfcheetah/seeds/slips.json re-derived from the selections' eval CSVs; with the early ramp seed 2
    follows the clock from 10 to 20 and leaves it at 22.5 and 25, where the default ramp's failing seeds leave it
    above 10."""
    import importlib.util

    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    spec = importlib.util.spec_from_file_location("slips", os.path.join(RESEARCH, "halfcheetah", "slips.py"))
    slips = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(slips)
    stored = json.load(open(os.path.join(d, "slips.json")))["runs"]
    for run, by_omega in stored.items():
        assert json.loads(json.dumps(slips.slips(slips.episodes(os.path.join(d, run))))) == by_omega, run
    on = {run: {w: (c["on_cycle"], c["episodes"]) for w, c in r.items()} for run, r in stored.items()}
    for run in ("hc-cvae-early-s2", "hc-cvae-early-s2-mid"):
        low = [on[run][w] for w in ("10", "12.5", "15", "17.5", "20")]
        high = [on[run][w] for w in ("22.5", "25")]
        assert sum(k for k, _ in low) >= 0.8 * sum(n for _, n in low) and sum(k for k, _ in high) <= 3
    for run in ("hc-cvae-gain4-s2", "hc-cvae-gain4-s3", "hc-cvae-top-s2"):
        assert all(on[run][w][0] == 0 for w in ("15", "17.5", "20", "22.5", "25")), run
    assert [on["hc-cvae-beta3-s2"][w] for w in ("10", "12.5", "15", "17.5", "20", "22.5", "25")] == \
        [(10, 12), (10, 12), (10, 12), (1, 12), (0, 12), (0, 12), (0, 12)]


def test_the_off_cycle_halfcheetah_strides_lock_to_the_clock():
    """research/halfcheetah/seeds/locks.json re-derived from every stored eval CSV; the strides that leave the cycle
    sit at small fractions of it well above chance, and at three quarters of the cycle at every omega from 15 to
    25, so at a different absolute frequency at each, not at one preferred stride."""
    import importlib.util
    import statistics

    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    spec = importlib.util.spec_from_file_location("locks", os.path.join(RESEARCH, "halfcheetah", "locks.py"))
    locks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(locks)
    stored = json.load(open(os.path.join(d, "locks.json")))
    rows = locks.episodes([d])
    got = json.loads(json.dumps(locks.summarize(rows)))
    assert got == {k: stored[k] for k in got}
    assert stored["slower_locked"] / stored["slower"] >= 2 * stored["chance"]
    # and so without the one gait near omega 10's cycle, which is near a fraction at some omegas
    assert stored["slower_not_preferred_locked"] / stored["slower_not_preferred"] >= 2 * stored["chance"]
    medians = []
    for w in (15.0, 17.5, 20.0, 22.5, 25.0):
        at = [r for r in rows if r["omega"] == w and abs(r["observed"] / r["cycle"] - 0.75) <= locks.TOL]
        assert len({r["run"] for r in at}) >= 5, w
        medians.append(statistics.median(r["observed"] for r in at))
        assert abs(medians[-1] / statistics.median(r["cycle"] for r in at) - 0.75) <= 0.01, w
    assert medians == sorted(medians) and medians[-1] - medians[0] > 5.0
    # the README's counts are the stored ones
    text = " ".join(open(os.path.join(d, "README.md")).read().split())
    st = stored
    for quoted in (f"{st['runs']} runs' selections and early checks",
                   f"Of the {st['off']:,} episodes off the cycle, {st['locked_any']:,} "
                   f"({st['locked_any'] / st['off']:.0%})".replace("%", " %"),
                   f"of the {st['slower']:,} at 0.2-0.9 of it, "
                   f"{st['slower_locked'] / st['slower']:.0%}".replace("%", " %"),
                   f"({st['preferred']}, in {st['preferred_runs']} runs)",
                   f"{st['slower_not_preferred_locked']} of the other {st['slower_not_preferred']} slower episodes "
                   f"({st['slower_not_preferred_locked'] / st['slower_not_preferred']:.0%})".replace("%", " %"),
                   "median " + " / ".join(f"{m:.1f}" for m in medians) + " rad/s"):
        assert quoted in text, quoted


def _one_failed_hc_run(arm: str, run: str) -> tuple[list[dict], tuple[float, float]]:
    """research/halfcheetah/seeds: a run of ``arm`` that fails (none of its 6 candidates passes, none chosen); its
    candidates' check rows and their slope range (rounded to 0.01)."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    assert run in json.load(open(os.path.join(d, "summary.json")))["arms"][arm]["runs"]
    sel = json.load(open(os.path.join(d, run, "selection.json")))
    assert sel["chosen"] is None and not sel["passes_heldout"]
    rows = json.load(open(os.path.join(d, run, "check.json")))["runs"]
    assert len(rows) == 6 and not any(r["passes"] for r in rows)
    slopes = [r["tracking"]["slope_vs_cycle"] for r in rows]
    return rows, (round(min(slopes), 2), round(max(slopes), 2))


def test_with_beta_3_the_halfcheetah_gait_locks_to_a_third_of_the_clock_above_15():
    """research/halfcheetah/seeds/README.md: beta 3 on seed 2 fails (0 of 6, slopes -0.50 to -0.05), its tracking
    error at the end is the passing runs' (0.09), and its off-cycle episodes at 17.5-25 step at a third of the
    cycle frequency.  On seed 3 it passes (1.720M chosen, held-out worst case 2,056-2,744 at every omega); on
    seed 1 it fails, so the arm is 1 of 3."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    a = json.load(open(os.path.join(d, "summary.json")))["arms"]["beta3"]
    assert (a["passes_heldout"], a["of"]) == (1, 3)
    sel = json.load(open(os.path.join(d, "hc-cvae-beta3-s3", "selection.json")))
    assert sel["chosen"] == "hc-cvae-beta3-s3-1.720M" and sel["passes_heldout"]
    ho = json.load(open(os.path.join(d, "hc-cvae-beta3-s3", "heldout.json")))["runs"][0]["per_omega"]
    assert (round(min(v["min_progress"] for v in ho.values())), round(max(v["min_progress"] for v in ho.values()))) \
        == (2056, 2744)
    _, slopes = _one_failed_hc_run("beta3", "hc-cvae-beta3-s2")
    assert slopes == (-0.50, -0.05)
    end = json.load(open(os.path.join(d, "order.json")))["runs"]["hc-cvae-beta3-s2"]["windows"][-1]
    assert round(end["tracking_error"], 2) == 0.09
    off = json.load(open(os.path.join(d, "slips.json")))["runs"]["hc-cvae-beta3-s2"]
    for w in ("17.5", "20", "22.5", "25"):
        assert abs(off[w]["off_observed_median"] / (off[w]["cycle"] / 3) - 1) < 0.02, w


def test_with_beta_3_on_seed_1_the_halfcheetah_gait_follows_the_clock_too_slowly_to_walk():
    """research/halfcheetah/seeds/README.md: beta 3 on seed 1 fails (0 of 6), yet 5 of its 6 candidates step at the
    cycle monotonically (slopes 0.99-1.00, the sixth 0.92) and 83 of its 84 episodes are on the cycle; each
    candidate's worst case at omega 10-25 is 102-461, below the walk bar; training progress per episode 163 / 400 /
    471 and 590 at 1.8-2.0M (every run before it 699-1,987 there), tracking error 0.20 at 0.5-0.7M and 0.07 at the
    end."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    rows, slopes = _one_failed_hc_run("beta3", "hc-cvae-beta3-s1")
    assert slopes == (0.92, 1.00) and sum(r["tracking"]["monotonic"] for r in rows) == 5
    assert all(r["modulates"] == r["tracking"]["monotonic"] and not r["walks"] for r in rows)
    worst = [min(v["min_progress"] for w, v in r["per_omega"].items() if float(w) in (10, 15, 20, 25)) for r in rows]
    assert (round(min(worst)), round(max(worst))) == (102, 461)
    slips = json.load(open(os.path.join(d, "slips.json")))["runs"]["hc-cvae-beta3-s1"]
    assert (sum(c["on_cycle"] for c in slips.values()), sum(c["episodes"] for c in slips.values())) == (83, 84)
    order = json.load(open(os.path.join(d, "order.json")))["runs"]
    w = order["hc-cvae-beta3-s1"]["windows"]
    assert [round(x["progress"]) for x in w[:3]] + [round(w[-1]["progress"])] == [163, 400, 471, 590]
    assert (round(w[1]["tracking_error"], 2), round(w[-1]["tracking_error"], 2)) == (0.20, 0.07)
    top_first = ("hc-cvae-lock5-top-s2", "hc-cvae-lock5-top-s3")
    end = {n: round(r["windows"][-1]["progress"]) for n, r in order.items() if n != "hc-cvae-beta3-s1"}
    # at the end the slowest but seven: later runs with the phase-lock term from the first update and the 2-value
    # feet-term restart 1003 at 3.5 and 2.5 after the screen; every other run at 615-1,987
    beta3_end = round(order["hc-cvae-beta3-s1"]["windows"][-1]["progress"])
    slower = sorted(n for n, v in end.items() if v < beta3_end)
    assert sorted(end[n] for n in slower) == [432, 482, 494, 498, 521, 528, 537]
    two_value = sorted(n for n in slower if n.startswith("hc-cvae-2v-"))
    assert two_value == ["hc-cvae-2v-feet5then2.5-s1003", "hc-cvae-2v-feet5then3.5-s1003"]
    assert all(n.startswith(("hc-cvae-feet5", "hc-cvae-lock5-")) for n in slower if n not in two_value)
    assert (min(v for n, v in end.items() if n not in slower), max(end.values())) == (615, 1987)
    for k in (1, 2):  # at 0.5-0.7M and 0.8-1.0M: the slowest of every run but the top-first ones, which are slower,
        # and (at 0.5-0.7M) restart 1005 of the feet term at 3 and 3.5 after the screen, and the 2-value feet-term
        # restart 1003 (at 0.5-1.0M), 1001 and seed 4 at 2.5 (at 0.8-1.0M)
        early = ("hc-cvae-2v-feet5then3.5-s1003", "hc-cvae-2v-feet5then2.5-s1003") + (
            ("hc-cvae-feet5then3-s1005", "hc-cvae-feet5then3.5-s1005") if k == 1 else  # one run to 0.86M
            ("hc-cvae-2v-feet5then3.5-s1001", "hc-cvae-2v-feet5then2.5-s1001", "hc-cvae-2v-feet5then2.5-s4"))
        before = [n for n in order if n not in top_first + early]
        assert min(before, key=lambda n: order[n]["windows"][k]["progress"]) == "hc-cvae-beta3-s1"
        assert all(order[n]["windows"][k]["progress"] < order["hc-cvae-beta3-s1"]["windows"][k]["progress"]
                   for n in top_first)


def test_the_top_first_phase_lock_runs_on_the_cycle_at_086m_fail_too_slow_and_off_it_at_the_top():
    """research/halfcheetah/seeds/README.md: with omega 25 alone first and the phase-lock term from the first update,
    seeds 2 and 3 (on the cycle at 0.86M) fail: 0 of 6 each, worst case per candidate over omega 10-25 315-510 and
    267-396, the one candidate that walks (seed 2 at 1.597M) at slope 0.14, the one that modulates (seed 3 at
    1.720M) at 395; on the cycle at omega 20 / 22.5 / 25 in 3 / 3 / 5 and 7 / 4 / 3 of 12 episodes."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    slips = json.load(open(os.path.join(d, "slips.json")))["runs"]
    quoted = {2: ((315, 510), (3, 3, 5)), 3: ((267, 396), (7, 4, 3))}
    for seed, (span, top) in quoted.items():
        run = f"hc-cvae-lock5-top-s{seed}"
        rows, _ = _one_failed_hc_run("phase-lock-5-top-first", run)
        worst = [min(v["min_progress"] for w, v in r["per_omega"].items() if float(w) in (10, 15, 20, 25))
                 for r in rows]
        assert (round(min(worst)), round(max(worst))) == span
        assert tuple(slips[run][w]["on_cycle"] for w in ("20", "22.5", "25")) == top
        assert all(slips[run][w]["episodes"] == 12 for w in ("20", "22.5", "25"))
        walk = [r for r in rows if r["walks"]]
        mod = [r for r in rows if r["modulates"]]
        if seed == 2:
            assert [r["label"] for r in walk] == [f"{run}-1.597M"] and not mod
            assert round(walk[0]["tracking"]["slope_vs_cycle"], 2) == 0.14
        else:
            assert [r["label"] for r in mod] == [f"{run}-1.720M"] and not walk
            assert round(mod[0]["per_omega"]["25.0"]["min_progress"]) == 395


def test_the_feet_term_on_seed_1_stays_on_the_cycle_and_runs_too_slowly():
    """research/halfcheetah/seeds/README.md: the phase-lock term on the feet from the first update, seed 1, fails:
    0 of 6, slopes 0.92-1.01, four candidates monotonic (and modulating), 80 of 84 episodes on the cycle, each
    candidate's worst case over omega 10-25 119-478, below the walk bar."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    rows, slopes = _one_failed_hc_run("phase-lock-5-feet-first-update", "hc-cvae-feet5-early-s1")
    assert slopes == (0.92, 1.01)
    assert sum(r["tracking"]["monotonic"] for r in rows) == sum(r["modulates"] for r in rows) == 4
    worst = [min(v["min_progress"] for w, v in r["per_omega"].items() if float(w) in (10, 15, 20, 25)) for r in rows]
    assert (round(min(worst)), round(max(worst))) == (119, 478) and not any(r["walks"] for r in rows)
    slips = json.load(open(os.path.join(d, "slips.json")))["runs"]["hc-cvae-feet5-early-s1"]
    assert (sum(c["on_cycle"] for c in slips.values()), sum(c["episodes"] for c in slips.values())) == (80, 84)


def _curve(d: str, run: str) -> list[dict]:
    with open(os.path.join(d, "curves", f"{run}.csv")) as f:
        return list(csv.DictReader(f))


def _same_logged_values(a: dict, b: dict) -> bool:
    """Two training-log rows equal in every value but the timings (NaN equal to NaN)."""
    return all(a[k] == b[k] for k in a if k not in TIMING_COLUMNS)


def _parts_at_the_switch(d: str, run: str, base: str) -> None:
    """``run``'s training log is ``base``'s, every logged value but the timings, through update 210 (0.86M steps,
    the screen's checkpoint) and parts from it at 211, the first rollout at the coefficient after the switch."""
    new, old = _curve(d, run), _curve(d, base)
    assert len(new) == len(old) == 488
    assert all(_same_logged_values(a, b) for a, b in zip(new[:210], old[:210])), run
    assert not _same_logged_values(new[210], old[210]), run


def test_the_feet_term_at_2_5_after_the_screen_passes_on_seed_1_and_fails_on_the_restart_of_seed_2():
    """research/halfcheetah/seeds/README.md, the feet term heavy up to the screen and 2.5 after it: seed 1 chooses
    1.475M (2 of 6 pass both stages) and passes held-out with the quoted worst cases; seed 1002 fails (0 of 6, every
    candidate above the walk bar, worst case 573-823, slopes 0.36-0.75, none monotonic; 0 of 12 episodes on the cycle
    at omega 20 and 22.5, 6 of 12 at 25). Both trained from the start: their logs are the feet arm's through update
    210 (0.86M steps), the screen's checkpoint, and part at 211, the first rollout paid 2.5."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    assert json.load(open(os.path.join(d, "summary.json")))["arms"]["phase-lock-5-feet-then-2.5"]["runs"] == [
        "hc-cvae-feet5then2.5-s1", "hc-cvae-feet5then2.5-s1002", "hc-cvae-feet5then2.5-s1003"]
    sel = json.load(open(os.path.join(d, "hc-cvae-feet5then2.5-s1", "selection.json")))
    assert sel["chosen"] == "hc-cvae-feet5then2.5-s1-1.475M" and sel["passes_heldout"]
    assert sel["configs"] and all(
        c["phase_lock"] == {"coef": 5.0, "tau": 1.0, "signal": "feet", "until": 0.43, "then": 2.5}
        and c["warmup_start"] == c["warmup_end"] == 0.0 for c in sel["configs"].values())
    rows = json.load(open(os.path.join(d, "hc-cvae-feet5then2.5-s1", "check.json")))["runs"]
    second = [r["label"] for r in rows if r["label"].endswith("-r2") and r["passes"]]
    assert second == ["hc-cvae-feet5then2.5-s1-1.475M-r2", "hc-cvae-feet5then2.5-s1-1.999M-r2"]
    row = "| seed 1, feet term 5 up to the screen, 2.5 after | 1.475M | "
    _assert_walks_as_quoted(d, "hc-cvae-feet5then2.5-s1", row, readme)
    rows, slopes = _one_failed_hc_run("phase-lock-5-feet-then-2.5", "hc-cvae-feet5then2.5-s1002")
    assert slopes == (0.36, 0.75) and not any(r["tracking"]["monotonic"] for r in rows)
    worst = [min(v["min_progress"] for w, v in r["per_omega"].items() if float(w) in (10, 15, 20, 25)) for r in rows]
    assert (round(min(worst)), round(max(worst))) == (573, 823) and all(r["walks"] for r in rows)
    on = json.load(open(os.path.join(d, "slips.json")))["runs"]["hc-cvae-feet5then2.5-s1002"]
    assert [(on[w]["on_cycle"], on[w]["episodes"]) for w in ("20", "22.5", "25")] == [(0, 12), (0, 12), (6, 12)]
    for run, base in (("hc-cvae-feet5then2.5-s1", "hc-cvae-feet5-early-s1"),
                      ("hc-cvae-feet5then2.5-s1002", "hc-cvae-feet5then1-s1002")):
        _parts_at_the_switch(d, run, base)


def test_the_feet_term_at_3_5_after_the_screen_passes_on_the_restart_of_seed_2_and_is_too_slow_on_seed_1():
    """research/halfcheetah/seeds/README.md, 3.5 after the screen: seed 1002 chooses 1.597M and passes held-out
    with the quoted worst cases; seed 1 fails on the cycle and too slow at the top (0 of 6 candidates walk, slopes
    0.52-1.01, four monotonic, worst case 385 at best at omega 25). Each went on from the 2.5 arm's 0.86M checkpoint
    of its seed at 3.5: its log is that run's through update 210 and parts from it at 211; and after the switch
    the seed that passed stepped at the cycle at the top at every kept checkpoint, the two that failed left it."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    sel = json.load(open(os.path.join(d, "hc-cvae-feet5then3.5-s1002", "selection.json")))
    assert sel["chosen"] == "hc-cvae-feet5then3.5-s1002-1.597M" and sel["passes_heldout"]
    rows = json.load(open(os.path.join(d, "hc-cvae-feet5then3.5-s1002", "check.json")))["runs"]
    assert sum(r["passes"] for r in rows if r["label"].endswith("-r2")) == 5
    for run in ("hc-cvae-feet5then3.5-s1002", "hc-cvae-feet5then3.5-s1"):
        cfgs = json.load(open(os.path.join(d, run, "selection.json")))["configs"]
        assert cfgs and all(c["phase_lock"] == {"coef": 5.0, "tau": 1.0, "signal": "feet", "until": 0.43, "then": 3.5}
                            for c in cfgs.values()), run
    _assert_walks_as_quoted(d, "hc-cvae-feet5then3.5-s1002",
                            "| seed 2 (restart 1002), feet term 5 up to the screen, 3.5 after | 1.597M | ", readme)
    # restart 1003, off the cycle at its screen, passes: the screen's first miss off the cycle
    sel = json.load(open(os.path.join(d, "hc-cvae-feet5then3.5-s1003", "selection.json")))
    assert sel["chosen"] == "hc-cvae-feet5then3.5-s1003-1.966M" and sel["passes_heldout"]
    _assert_walks_as_quoted(d, "hc-cvae-feet5then3.5-s1003",
                            "| seed 3 (restart 1003), feet term 5 up to the screen, 3.5 after | 1.966M | ", readme)
    with open(os.path.join(d, "hc-cvae-feet5then3.5-s1003", "eval_hc-cvae-feet5then3.5-s1003-1.966M-ho.csv")) as f:
        assert all(abs(float(r["observed_omega"]) / float(r["cycle_omega"]) - 1) < 0.02 for r in csv.DictReader(f))
    arm = json.load(open(os.path.join(d, "summary.json")))["arms"]["phase-lock-5-feet-then-3.5"]
    assert (arm["passes_heldout"], arm["of"]) == (4, 6)  # with restarts 1005 and 1006 (below)
    rows, slopes = _one_failed_hc_run("phase-lock-5-feet-then-3.5", "hc-cvae-feet5then3.5-s1")
    assert slopes == (0.52, 1.01) and sum(r["tracking"]["monotonic"] for r in rows) == 4
    assert not any(r["walks"] for r in rows)
    assert round(max(r["per_omega"]["25.0"]["min_progress"] for r in rows)) == 385
    for run, base in (("hc-cvae-feet5then3.5-s1", "hc-cvae-feet5then2.5-s1"),
                      ("hc-cvae-feet5then3.5-s1002", "hc-cvae-feet5then2.5-s1002")):
        _parts_at_the_switch(d, run, base)
    after = json.load(open(os.path.join(d, "after-switch", "after_switch.json")))["rows"]
    late = {}
    for r in after:
        late.setdefault(r["run"], []).append((r["at"], r["on_top_cycle"]))
    for run in ("hc-cvae-feet5then3.5-s1002", "hc-cvae-feet5then2.5-s1"):
        assert len(late[run]) == 4 and all(on for _, on in late[run]), run
    assert not any(on for _, on in late["hc-cvae-feet5then2.5-s1002"])
    assert [on for at, on in sorted(late["hc-cvae-feet5then3.5-s1"])] == [True, False, False, False]
    assert [on for at, on in sorted(late["hc-cvae-feet5then3.5-s1004"])] == [False, True, True, True]
    # restart 1004, off the cycle at its screen, fails held-out on one episode at omega 25 at three quarters of it
    sel = json.load(open(os.path.join(d, "hc-cvae-feet5then3.5-s1004", "selection.json")))
    assert sel["chosen"] == "hc-cvae-feet5then3.5-s1004-1.720M" and not sel["passes_heldout"]
    held = json.load(open(os.path.join(d, "hc-cvae-feet5then3.5-s1004", "heldout.json")))["runs"][0]
    assert held["walks"] and not held["tracking"]["monotonic"] and round(held["tracking"]["slope_vs_cycle"], 2) == 0.86
    with open(os.path.join(d, "hc-cvae-feet5then3.5-s1004", "eval_hc-cvae-feet5then3.5-s1004-1.720M-ho.csv")) as f:
        off = [r for r in csv.DictReader(f) if abs(float(r["observed_omega"]) / float(r["cycle_omega"]) - 1) > 0.1]
    assert [(float(r["omega"]), round(float(r["observed_omega"]) / float(r["cycle_omega"]), 2)) for r in off] == \
        [(25.0, 0.75)]


def test_the_feet_term_at_3_after_the_screen_passes_on_seeds_1_and_2_and_fails_on_seed_3():
    """research/halfcheetah/seeds/README.md, 3 after the screen: seed 1 chooses 1.475M and restart 1002 1.999M, both
    pass held-out with the quoted worst cases, every held-out episode within 2 % of the cycle; restart 1003 (off the
    cycle at 0.86M) fails, 0 of 6, slopes 0.37-0.75, none monotonic, and restart 1004 fails; with restarts 1005 and
    1006 (below) the arm is 3 of 6.
    Each of seeds 1-3 went on from the 2.5 arm's 0.86M checkpoint of its seed: its log is that run's through update
    210 and parts from it at 211."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    arm = json.load(open(os.path.join(d, "summary.json")))["arms"]["phase-lock-5-feet-then-3"]
    assert arm["runs"] == ["hc-cvae-feet5then3-s1", "hc-cvae-feet5then3-s1002", "hc-cvae-feet5then3-s1003",
                           "hc-cvae-feet5then3-s1004", "hc-cvae-feet5then3-s1005", "hc-cvae-feet5then3-s1006"]
    assert (arm["passes_heldout"], arm["of"]) == (3, 6)
    sel = json.load(open(os.path.join(d, "hc-cvae-feet5then3-s1004", "selection.json")))
    assert sel["chosen"] is None and not sel["passes_heldout"]
    on = json.load(open(os.path.join(d, "slips.json")))["runs"]["hc-cvae-feet5then3-s1004"]
    assert [(on[w]["on_cycle"], on[w]["episodes"]) for w in ("17.5", "20")] == [(0, 16), (0, 16)]
    for run, chosen, row in (("hc-cvae-feet5then3-s1", "1.475M", "| seed 1, feet term 5 up to the screen, 3 after"),
                             ("hc-cvae-feet5then3-s1002", "1.999M",
                              "| seed 2 (restart 1002), feet term 5 up to the screen, 3 after")):
        sel = json.load(open(os.path.join(d, run, "selection.json")))
        assert sel["chosen"] == f"{run}-{chosen}" and sel["passes_heldout"], run
        assert all(c["phase_lock"]["then"] == 3.0 and c["phase_lock"]["until"] == 0.43 for c in sel["configs"].values())
        _assert_walks_as_quoted(d, run, f"{row} | {chosen} | ", readme)
        with open(os.path.join(d, run, f"eval_{run}-{chosen}-ho.csv")) as f:
            assert all(abs(float(r["observed_omega"]) / float(r["cycle_omega"]) - 1) < 0.02 for r in csv.DictReader(f))
    rows, slopes = _one_failed_hc_run("phase-lock-5-feet-then-3", "hc-cvae-feet5then3-s1003")
    assert slopes == (0.37, 0.75) and not any(r["tracking"]["monotonic"] for r in rows)
    assert sum(r["walks"] for r in rows) == 3
    for s_ in ("1", "1002", "1003"):
        _parts_at_the_switch(d, f"hc-cvae-feet5then3-s{s_}", f"hc-cvae-feet5then2.5-s{s_}")


def test_seed_1003_fails_in_both_arms_light_after_the_screen_as_predicted():
    """research/halfcheetah/seeds/README.md: seed 3's restart 1003, off the cycle at 0.86M, fails at 1 after the
    screen (0 of 6, slopes 0.28-0.90, worst case 385-900, three above the walk bar, 1 of 12 episodes on the cycle
    at 22.5) and at 2.5 (slopes 0.20-0.91, worst case 195-784, five above it); the two runs are one to 0.86M; the
    arms are 0 of 3 and 1 of 3."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    arms = json.load(open(os.path.join(d, "summary.json")))["arms"]
    assert (arms["phase-lock-5-feet-then-1"]["passes_heldout"], arms["phase-lock-5-feet-then-1"]["of"]) == (0, 3)
    assert (arms["phase-lock-5-feet-then-2.5"]["passes_heldout"], arms["phase-lock-5-feet-then-2.5"]["of"]) == (1, 3)
    on = json.load(open(os.path.join(d, "slips.json")))["runs"]
    for arm, run, slopes, worst, walk in (("phase-lock-5-feet-then-1", "hc-cvae-feet5then1-s1003", (0.28, 0.90),
                                            (385, 900), 3),
                                           ("phase-lock-5-feet-then-2.5", "hc-cvae-feet5then2.5-s1003", (0.20, 0.91),
                                            (195, 784), 5)):
        rows, got = _one_failed_hc_run(arm, run)
        assert got == slopes and not any(r["tracking"]["monotonic"] for r in rows), run
        w = [min(v["min_progress"] for k, v in r["per_omega"].items() if float(k) in (10, 15, 20, 25)) for r in rows]
        assert (round(min(w)), round(max(w))) == worst and sum(r["walks"] for r in rows) == walk, run
    assert (on["hc-cvae-feet5then1-s1003"]["22.5"]["on_cycle"], on["hc-cvae-feet5then1-s1003"]["22.5"]["episodes"]) \
        == (1, 12)
    assert [on["hc-cvae-feet5then2.5-s1003"][w]["on_cycle"] for w in ("15", "17.5", "20", "22.5", "25")] == \
        [8, 6, 5, 4, 2]
    a, b = _curve(d, "hc-cvae-feet5then1-s1003"), _curve(d, "hc-cvae-feet5then2.5-s1003")
    assert all(_same_logged_values(x, y) for x, y in zip(a[:210], b[:210])) and not _same_logged_values(a[210], b[210])


def test_the_two_value_halfcheetah_runs_fail_with_one_gait_and_between_the_trained_omegas():
    """research/halfcheetah/seeds/README.md: the 2-value CVAE on seed 1 fails with one gait (slopes -0.19 to 0.07,
    none monotonic, 7.0-14.0 rad/s, worst case 769-1,875); on seed 3 it steps at the cycle at 10 and 20-25 and
    leaves it at 12.5-17.5 (13 of 42 episodes on the cycle); the one candidate monotonic on reset seeds 0-1 is not
    on 2-3."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    rows, slopes = _one_failed_hc_run("two-value", "hc-cvae-2v-s1")
    assert slopes == (-0.19, 0.07) and not any(r["tracking"]["monotonic"] for r in rows)
    per = [v for r in rows for v in r["per_omega"].values()]
    assert (round(min(v["observed_omega"] for v in per), 1), round(max(v["observed_omega"] for v in per), 1)) \
        == (7.0, 14.0)
    assert (round(min(v["min_progress"] for v in per)), round(max(v["min_progress"] for v in per))) == (769, 1875)
    sel = json.load(open(os.path.join(d, "hc-cvae-2v-s3", "selection.json")))
    assert sel["chosen"] is None and not sel["passes_heldout"]
    rows = json.load(open(os.path.join(d, "hc-cvae-2v-s3", "check.json")))["runs"]
    first = [r for r in rows if not r["label"].endswith("-r2")]
    assert len(first) == 6
    s = [r["tracking"]["slope_vs_cycle"] for r in first]
    assert (round(min(s), 2), round(max(s), 2)) == (0.88, 1.17)
    assert [r["label"] for r in first if r["passes"]] == ["hc-cvae-2v-s3-1.966M"]
    assert [r["passes"] for r in rows if r["label"] == "hc-cvae-2v-s3-1.966M-r2"] == [False]
    on = json.load(open(os.path.join(d, "slips.json")))["runs"]["hc-cvae-2v-s3"]
    assert sum(on[w]["on_cycle"] for w in ("12.5", "15", "17.5")) == 13
    assert [on[w]["on_cycle"] for w in ("20", "22.5", "25")] == [13, 14, 13]
    assert all(on[w]["episodes"] == 14 for w in ("12.5", "15", "17.5", "20", "22.5", "25"))


def test_the_top_weighted_halfcheetah_run_keeps_one_gait_and_the_pay_the_readme_quotes():
    """research/halfcheetah/seeds/README.md: p(omega) weighted toward 20 and 25 fails on seed 2 (0 of 6 candidates,
    slopes -0.05 to 0.13, none monotonic, worst case 1,333-1,759), and at 1.8-2.0M the one-gait runs are not paid
    less per step (env reward + clock terms) than the passing ones."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    rows, slopes = _one_failed_hc_run("top-weighted", "hc-cvae-top-s2")
    assert not any(r["tracking"]["monotonic"] for r in rows) and slopes == (-0.05, 0.13)
    worst = [v["min_progress"] for r in rows for v in r["per_omega"].values()]
    assert (round(min(worst)), round(max(worst))) == (1333, 1759)
    end = {k: r["windows"][-1] for k, r in json.load(open(os.path.join(d, "order.json")))["runs"].items()}
    paid = {k: (round(w["env_reward_per_step"], 2), round(w["clock_terms_per_step"], 2),
                round(w["env_reward_per_step"] + w["clock_terms_per_step"], 2)) for k, w in end.items()}
    assert paid["hc-cvae-gain4-s1"] == (1.46, 0.16, 1.62) and paid["hc-cvae-early-s3"] == (1.10, 0.31, 1.42)
    assert paid["hc-cvae-gain4-s2"] == (1.66, -0.26, 1.40) and paid["hc-cvae-gain4-s3"] == (2.05, -0.30, 1.75)
    assert paid["hc-cvae-top-s2"] == (1.58, -0.08, 1.50)
    assert max(paid[k][2] for k in ("hc-cvae-gain4-s2", "hc-cvae-gain4-s3", "hc-cvae-top-s2")) > \
        min(paid[k][2] for k in ("hc-cvae-gain4-s1", "hc-cvae-early-s3"))


def test_the_mirror_arm_numbers_the_readme_quotes():
    """two-value-bound/README.md's mirror section: seeds 9 and 10 with the mirror term pass both stages on 4 and 2 of
    6 candidates (0 of 6 each without) and fail held-out (seed 10 at omega 10, reset seed 5, turned past pi/2); none
    of their failing stage-1 cells between the trained omegas veers (2 of 5 and 11 of 11 without).  Seed 13 passes
    held-out with the term and without it; two of its three failing cells between veer (none fails without).
    Seed 11, with the term only, passes both stages at all 6 candidates and held-out (1.843M); seed 12 at its last
    3 and held-out (1.999M), its 4 failing cells between the trained omegas none veering: 3 of 5 in all."""
    d = os.path.join(RESEARCH, "two-value-bound", "mirror-2e6")
    s = json.load(open(os.path.join(d, "summary.json")))
    arm = s["arms"]["clock-gain + mirror 1, 2-value"]
    assert arm["of"] >= 2
    chosen = {9: ("ant-cvae-mirror-s9-1.720M", False), 10: ("ant-cvae-mirror-s10-1.966M", False),
              13: ("ant-cvae-mirror-s13-1.966M", True), 11: ("ant-cvae-mirror-s11-1.843M", True),
              12: ("ant-cvae-mirror-s12-1.999M", True)}
    for seed, (label, passes) in chosen.items():
        sel = json.load(open(os.path.join(d, f"ant-cvae-mirror-s{seed}", "selection.json")))
        assert sel["chosen"] == label and sel["passes_heldout"] == passes
    assert s["arms"]["clock-gain, 2-value, seeds 9, 10, 13"]["passes_heldout"] == 1
    assert (arm["passes_heldout"], arm["of"]) == (3, 5) and [round(100 * x) for x in arm["ci95"]] == [15, 95]
    with open(os.path.join(d, "ant-cvae-mirror-s10", "eval_ant-cvae-mirror-s10-1.966M-ho.csv")) as f:
        bad = [r for r in csv.DictReader(f) if float(r["progress_return"]) < 500]
    assert [(float(r["omega"]), int(r["seed"])) for r in bad] == [(10.0, 5)] and abs(float(bad[0]["net_turn"])) > 1.57
    fm = s["failure_modes"]
    quoted = {"ant-cvae-mirror-s9": (10, 2, 0), "ant-cvae-gain-s9": (7, 5, 2),
              "ant-cvae-mirror-s10": (11, 1, 0), "ant-cvae-gain-s10": (1, 11, 11),
              "ant-cvae-mirror-s13": (9, 3, 2), "ant-cvae-gain-s13": (12, 0, 0), "ant-cvae-mirror-s11": (12, 0, 0),
              "ant-cvae-mirror-s12": (8, 4, 0)}
    for run, cells in quoted.items():
        b = fm[run]["between"]
        assert (b["walks"]["cells"], b["fails"]["cells"], b["fails"]["modes"]["veered"]) == cells, run


def test_the_top_first_curriculum_passes_on_seed_2():
    """research/halfcheetah/seeds/README.md: omegas 20 and 25 first, on seed 2 (the seed every other fix failed on),
    passes held-out: 1.720M chosen, worst case 1,814-2,345 at every omega, on the cycle in 120 of 126 episodes.
    On seeds 1 and 3 it fails (0 of 6 candidates each), so the arm is 1 of 3."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    a = json.load(open(os.path.join(d, "summary.json")))["arms"]["top-first"]
    assert (a["passes_heldout"], a["of"]) == (1, 3)
    for seed in (1, 3):
        failed = json.load(open(os.path.join(d, f"hc-cvae-first-s{seed}", "selection.json")))
        assert failed["chosen"] is None and not failed["passes_heldout"]
    sel = json.load(open(os.path.join(d, "hc-cvae-first-s2", "selection.json")))
    assert sel["chosen"] == "hc-cvae-first-s2-1.720M" and sel["passes_heldout"]
    assert sel["configs"] and all(c["first_omegas"] == [20.0, 25.0] for c in sel["configs"].values())
    ho = json.load(open(os.path.join(d, "hc-cvae-first-s2", "heldout.json")))["runs"][0]["per_omega"]
    assert (round(min(v["min_progress"] for v in ho.values())), round(max(v["min_progress"] for v in ho.values()))) \
        == (1814, 2345)


def test_the_slow_gait_formed_inside_the_curriculum_on_seed_1():
    """research/halfcheetah/seeds/README.md, seed 1 with the curriculum: at 0.49M steps, when p(omega) was {20, 25}
    alone, its gait stepped at 6.7-7.7 rad/s at every omega (a third of the cycle at 25), while seed 2's stepped at
    the cycle at 15-25; the table quotes the observed frequencies of curriculum-mid/."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds", "curriculum-mid")

    def observed(seed, at):
        with open(os.path.join(d, f"eval_hc-cvae-first-s{seed}-{at}.csv")) as f:
            rows = list(csv.DictReader(f))
        by_seed = sorted(rows, key=lambda r: int(r["seed"]))  # reset seeds 0, 1 in the README's order
        return {float(r["omega"]): [float(x["observed_omega"]) for x in by_seed if x["omega"] == r["omega"]]
                for r in rows}, {float(r["omega"]): float(r["cycle_omega"]) for r in rows}

    slow, cycle = observed(1, "0.491M")
    assert all(6.5 < f < 8.0 for fs in slow.values() for f in fs)
    locked, _ = observed(2, "0.491M")
    assert all(abs(f - cycle[w]) / cycle[w] < 0.1 for w in (15.0, 20.0, 25.0) for f in locked[w])
    readme = open(os.path.join(RESEARCH, "halfcheetah", "seeds", "README.md")).read()
    for seed, at in ((1, "0.491M"), (1, "0.860M"), (2, "0.491M"), (2, "0.860M")):
        obs, _ = observed(seed, at)
        row = " / ".join(", ".join(f"{f:.1f}" for f in obs[w]) for w in sorted(obs))
        assert f"| seed {seed}, {at[:4]}M | {row} | " in readme, (seed, at, row)


def test_the_gait_at_the_top_omegas_at_0_86m_tells_every_halfcheetah_verdict():
    """research/halfcheetah/seeds/README.md, when the outcome is decided: re-derived from the stored early-check
    CSVs and each run's selection.json, the 4 runs on the cycle at omega 20 and 25 at 0.86M all pass held-out and
    the 9 off it all fail (Fisher's exact p = 0.0014); at 0.49M 2 / 0 and 2 / 9 (p = 0.077); the two runs
    predicted before their verdicts failed as predicted; of two 2-value CVAE runs, the one off the cycle fails
    and the one on it fails too (0.86M: 4 / 1 and 0 / 12, p = 0.0021; 0.49M: 2 / 2 and 2 / 11)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("early_check",
                                                  os.path.join(RESEARCH, "halfcheetah", "early_check.py"))
    ec = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ec)
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    stored = json.load(open(os.path.join(d, "early-check", "early_check.json")))
    runs = {r["run"] for r in stored["rows"] if r["passes_heldout"] is not None}
    # every run the protocol selected (its last kept checkpoints, --run), none left out; the folders of
    # checkpoints checked outside it (--checkpoints) are not runs
    assert runs == {os.path.basename(os.path.dirname(p)) for p, sel in _stored_selections("halfcheetah/seeds")
                    if os.path.basename(os.path.dirname(p)).startswith("hc-cvae-") and " --run " in sel["command"]}
    for r in stored["rows"]:
        ev = ec.read_eval(os.path.join(d, "early-check", f"eval_{r['run']}-{r['at']}.csv"))
        assert ec.on_top_cycle(ev) == r["on_top_cycle"], r["run"]
        sel = os.path.join(d, r["run"], "selection.json")
        assert (json.load(open(sel))["passes_heldout"] if os.path.exists(sel) else None) == r["passes_heldout"]
    got = {at: ec.agreement([r for r in stored["rows"] if r["at"] == at]) for at in ("0.491M", "0.860M")}
    # with hc-cvae-first-s3, hc-cvae-beta3-s1, hc-cvae-2v-s1 (predicted to fail) and hc-cvae-2v-s3 (predicted to
    # pass), each predicted before it was judged: the last one is the rule's one miss
    # and the middle-first curriculum's seeds 1 (predicted to pass) and 2 (predicted to fail), as predicted, and the
    # phase-lock term's seed 1 (predicted to pass), as predicted, and its seeds 2 and 3 at 5 from the first update
    # (predicted to fail), as predicted, and its seeds 2 and 3 with omega 25 first (predicted to pass), against it
    # and the feet term's seed 1 (predicted to pass), against it
    # and the feet term light after 0.86M: seeds 1 and 1002 (predicted to pass), against it
    # and the feet term at 2.5 after 0.86M: seeds 1 (predicted to pass), as predicted, and 1002 (the same), against it
    # and seed 1003 of both (predicted to fail), as predicted
    # and the feet term at 3.5 and 3 after 0.86M: seeds 1 and 1002 (predicted to pass), three of four as predicted;
    # restarts 1003 and 1004 (both; predicted to fail): 1003 at 3.5 passes, the screen's first miss off the cycle
    # and the feet term at 3 after 0.86M, restarts 1005 and 1006 (predicted to pass): 1006 as predicted, 1005 against it
    # and the same two restarts at 3.5 (predicted to pass), as predicted
    # and the 2-value CVAE with the feet term at 3.5 after 0.86M: seed 2 (predicted to pass), against it, and
    # restarts 1001 and 1003 (predicted to fail), as predicted
    # and the same seed 2 and restart 1003 at 2.5 after 0.86M (predicted to pass and to fail), as predicted
    # and restart 1001 at 2.5 (predicted to fail), against it: the screen's second miss off the cycle
    # and the 2.5 arm's fresh seeds 4 and 5 (predicted to pass): 5 as predicted, 4 against it, and seed 6's
    # restart 1006 (predicted to pass), as predicted
    assert got["0.860M"] == {"on_pass": 16, "on_fail": 11, "off_pass": 2, "off_fail": 23}
    assert got["0.491M"] == {"on_pass": 10, "on_fail": 8, "off_pass": 8, "off_fail": 26}
    late = {r["run"]: (r["on_top_cycle"], r["passes_heldout"]) for r in stored["rows"] if r["at"] == "0.860M"}
    assert late["hc-cvae-feet5then3.5-s1003"] == (False, True) and late["hc-cvae-feet5then3.5-s1004"] == (False, False)
    assert late["hc-cvae-feet5then3-s1006"] == (True, True) and late["hc-cvae-feet5then3-s1005"] == (True, False)
    assert late["hc-cvae-feet5then3.5-s1005"] == late["hc-cvae-feet5then3.5-s1006"] == (True, True)
    assert late["hc-cvae-2v-feet5then3.5-s2"] == (True, False)
    assert late["hc-cvae-2v-feet5then3.5-s1001"] == late["hc-cvae-2v-feet5then3.5-s1003"] == (False, False)
    assert late["hc-cvae-2v-feet5then2.5-s2"] == (True, True)
    assert late["hc-cvae-2v-feet5then2.5-s1003"] == (False, False)
    assert late["hc-cvae-2v-feet5then2.5-s1001"] == (False, True)
    assert late["hc-cvae-2v-feet5then2.5-s5"] == (True, True) and late["hc-cvae-2v-feet5then2.5-s4"] == (True, False)
    assert late["hc-cvae-2v-feet5then2.5-s1006"] == (True, True)
    for run in ("hc-cvae-first-s3", "hc-cvae-beta3-s1", "hc-cvae-2v-s1"):
        assert late[run] == (False, False), run
    assert late["hc-cvae-2v-s3"] == (True, False)
    assert late["hc-cvae-mid-s1"] == (True, True) and late["hc-cvae-mid-s2"] == (False, False)
    assert late["hc-cvae-lock-s1"] == (True, True)
    assert late["hc-cvae-lock5-early-s2"] == late["hc-cvae-lock5-early-s3"] == (False, False)
    assert late["hc-cvae-lock5-top-s2"] == late["hc-cvae-lock5-top-s3"] == (True, False)
    assert late["hc-cvae-feet5-early-s1"] == (True, False)
    assert late["hc-cvae-feet5then1-s1"] == late["hc-cvae-feet5then1-s1002"] == (True, False)
    assert late["hc-cvae-feet5then2.5-s1"] == (True, True) and late["hc-cvae-feet5then2.5-s1002"] == (True, False)
    assert late["hc-cvae-feet5then1-s1003"] == late["hc-cvae-feet5then2.5-s1003"] == (False, False)
    # screened at 0.86M and not judged: the 2-value CVAE's seed 2, the VAE's seeds 1-3, the middle-first
    # curriculum's seeds 3-5, the phase-lock term's seeds 2-3 (at coefficients 1 and 5), its seed 1 at 5 from the
    # first update, its seeds 1-3 there with the policy told the omega and at 20, seeds 2-3 on the feet and their
    # restart 1003, all off the cycle, seed 4 of the feet term at 3.5 after it, off the cycle, and the feet's
    # restart 1002, on it (its continuation is judged under another name), and seeds 5 and 6 of the feet term at 3
    # after it, off the cycle, and seeds 1 and 3 of the 2-value CVAE with the feet term at 3.5 after it, off the
    # cycle (their restarts are judged), and seed 6 of the 2-value CVAE at 2.5 after it, off the cycle
    assert {r: v for r, v in late.items() if v[1] is None} == {"hc-cvae-feet5-early-s1002": (True, None)} | {
        r: (False, None) for r in ("hc-cvae-2v-s2", "hc-vae-s1", "hc-vae-s2", "hc-vae-s3", "hc-cvae-mid-s3",
                                   "hc-cvae-mid-s4", "hc-cvae-mid-s5", "hc-cvae-lock-s2", "hc-cvae-lock-s3",
                                   "hc-cvae-lock5-s2", "hc-cvae-lock5-s3", "hc-cvae-lock5-early-s1",
                                   "hc-cvae-lock5-omega-s1", "hc-cvae-lock5-omega-s2", "hc-cvae-lock5-omega-s3",
                                   "hc-cvae-lock20-early-s1", "hc-cvae-lock20-early-s2",
                                   "hc-cvae-lock20-early-s3", "hc-cvae-lock5-top-s1",
                                   "hc-cvae-feet5-early-s2", "hc-cvae-feet5-early-s3", "hc-cvae-feet5-early-s1003",
                                   "hc-cvae-feet5then3.5-s4", "hc-cvae-feet5then3-s5", "hc-cvae-feet5then3-s6",
                                   "hc-cvae-2v-feet5then3.5-s1", "hc-cvae-2v-feet5then3.5-s3",
                                   "hc-cvae-2v-feet5then2.5-s6")}
    assert round(ec.fisher_exact(4, 1, 0, 12), 4) == 0.0021
    assert round(ec.fisher_exact(5, 1, 0, 13), 4) == 0.0005 and round(ec.fisher_exact(2, 3, 3, 11), 2) == 0.57
    assert round(ec.fisher_exact(6, 1, 0, 13), 4) == 0.0002 and round(ec.fisher_exact(3, 3, 3, 11), 2) == 0.30
    assert round(ec.fisher_exact(6, 1, 0, 15), 4) == 0.0001 and round(ec.fisher_exact(3, 3, 3, 13), 2) == 0.28
    assert round(ec.fisher_exact(6, 3, 0, 15), 4) == 0.0006 and round(ec.fisher_exact(3, 3, 3, 15), 2) == 0.14
    assert round(ec.fisher_exact(6, 4, 0, 15), 4) == 0.0012 and round(ec.fisher_exact(3, 4, 3, 15), 2) == 0.30
    assert round(ec.fisher_exact(6, 6, 0, 15), 4) == 0.0031 and round(ec.fisher_exact(3, 5, 3, 16), 2) == 0.32
    assert round(ec.fisher_exact(7, 7, 0, 15), 4) == 0.0022 and round(ec.fisher_exact(4, 5, 3, 17), 2) == 0.16
    assert round(ec.fisher_exact(7, 7, 0, 17), 4) == 0.0013 and round(ec.fisher_exact(4, 5, 3, 19), 2) == 0.15
    assert round(ec.fisher_exact(10, 8, 1, 20), 4) == 0.0008 and round(ec.fisher_exact(5, 6, 6, 22), 2) == 0.23
    assert round(ec.fisher_exact(11, 9, 1, 20), 4) == 0.0005 and round(ec.fisher_exact(6, 7, 6, 22), 2) == 0.15
    assert round(ec.fisher_exact(13, 9, 1, 20), 4) == 0.0002 and round(ec.fisher_exact(8, 7, 6, 22), 2) == 0.05
    assert round(ec.fisher_exact(13, 10, 1, 22), 4) == 0.0002 and round(ec.fisher_exact(8, 8, 6, 24), 4) == 0.0482
    assert round(ec.fisher_exact(14, 10, 1, 23), 4) == 0.0001 and round(ec.fisher_exact(9, 8, 6, 25), 4) == 0.0242
    assert round(ec.fisher_exact(14, 10, 2, 23), 4) == 0.0002 and round(ec.fisher_exact(9, 8, 7, 25), 4) == 0.0527
    assert round(ec.fisher_exact(15, 11, 2, 23), 4) == 0.0002 and round(ec.fisher_exact(9, 8, 8, 26), 4) == 0.0580
    assert round(ec.fisher_exact(16, 11, 2, 23), 4) == 0.0001 and round(ec.fisher_exact(10, 8, 8, 26), 4) == 0.0322
    assert ec.fisher_exact(4, 0, 0, 9) == pytest.approx(1 / 715)  # the one table as extreme: 1 / C(13, 4)
    assert round(ec.fisher_exact(2, 0, 2, 9), 3) == 0.077
    assert ec.fisher_exact(2, 2, 2, 2) == pytest.approx(1.0)


def _assert_walks_as_quoted(d: str, run: str, row: str, readme: str) -> None:
    """``run``'s held-out worst-case progress is >= 500 at every checked omega, and the README's row starting
    ``row`` quotes it."""
    per = json.load(open(os.path.join(d, run, "heldout.json")))["runs"][0]["per_omega"]
    worst = [round(v["min_progress"]) for v in per.values()]
    assert min(worst) >= 500
    assert f"{row}{' / '.join(f'{w:,}' for w in worst)} | " in readme


def test_the_middle_first_curriculum_passes_on_seed_1_and_fails_on_seed_2():
    """research/halfcheetah/seeds/README.md, a curriculum at the middle omega first: seed 1 chooses 1.966M and
    passes held-out with the quoted worst cases at omega 10-25; seed 2 chooses nothing; both ran with p(omega) =
    {15} for the first quarter of the run."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    one, two = (json.load(open(os.path.join(d, f"hc-cvae-mid-s{s}", "selection.json"))) for s in (1, 2))
    assert one["chosen"] == "hc-cvae-mid-s1-1.966M" and one["passes_heldout"]
    assert two["chosen"] is None and not two["passes_heldout"]
    for sel in (one, two):
        assert sel["configs"] and all(c["first_omegas"] == [15.0] and c["first_omegas_until"] == 0.25
                                      for c in sel["configs"].values())
    _assert_walks_as_quoted(d, "hc-cvae-mid-s1", "| seed 1, omega 15 first | 1.966M | ", readme)


def test_the_phase_lock_share_tells_the_stored_gaits_apart():
    """research/halfcheetah/seeds/README.md, a term that pays for motion at the clock's frequency: the quoted
    ranges of the share on and off the cycle (the stride within 10 % of it), and the table's rows, from the stored
    motion.py measurements."""
    d = os.path.join(RESEARCH, "halfcheetah")
    readme = open(os.path.join(d, "seeds", "README.md")).read()
    on, off = [], []
    for run in ("hc-cvae-gain4-s1", "hc-cvae-gain4-s2", "hc-cvae-mid-s1", "hc-cvae-mid-s2"):
        rows = json.load(open(os.path.join(d, "phase-lock", f"{run}.json")))["rows"]
        for r in rows:
            (on if abs(r["stride_omega"] / r["cycle_omega"] - 1.0) <= 0.10 else off).append(r["phase_lock_share"])
        assert " / ".join(f"{r['phase_lock_share']:.2f}" for r in rows) in readme.split(f"| {run} (")[1].split("\n")[0]
    quoted = f"would pay {min(on):.2f}-{max(on):.2f} per step, off it {min(off):.2f}-{max(off):.2f}"
    assert quoted in readme.replace("\n", " ") and min(on) > max(off)


def test_the_feet_share_tells_joints_at_the_clock_over_feet_off_it_from_a_gait_on_the_cycle():
    """docs/recipes.md, the phase-lock term on the feet: the quoted ranges, from the stored motion.py measurements."""
    d = os.path.join(RESEARCH, "halfcheetah", "phase-lock")
    doc = open(os.path.join(RESEARCH, "..", "docs", "recipes.md")).read().replace("\n", " ")

    def rows(run):
        return json.load(open(os.path.join(d, f"{run}.json")))["rows"]

    def span(xs):
        return f"{min(xs):.2f}-{max(xs):.2f}"

    locked = rows("hc-cvae-lock5-omega-s2-0.860M")[1:]  # omega 15, 20, 25
    strides = " / ".join(f"{r['stride_omega']:.1f}" for r in locked)
    assert f"stride {strides} rad/s at omega 15 / 20 / 25" in doc
    assert all(abs(r["stride_omega"] / (0.75 * r["cycle_omega"]) - 1) < 0.1 for r in locked[:2])
    assert f"joints {span([r['phase_lock_share'] for r in locked])}, feet " \
           f"{span([r['feet_lock_share'] for r in locked])}" in doc
    on = rows("hc-cvae-gain4-s1")
    assert all(abs(r["stride_omega"] / r["cycle_omega"] - 1) < 0.02 for r in on)
    assert f"joints {span([r['phase_lock_share'] for r in on])}, feet {span([r['feet_lock_share'] for r in on])}" in doc
    assert min(r["feet_lock_share"] for r in on) > max(r["feet_lock_share"] for r in locked)
    top = rows("hc-cvae4-clock")[-1]
    assert f"strides at {top['stride_omega']:.1f} rad/s (cycle {top['cycle_omega']:.1f}) with a feet share of " \
           f"{top['feet_lock_share']:.2f}" in doc


def test_the_phase_lock_term_passes_on_seed_1_as_predicted():
    """research/halfcheetah/seeds/README.md, the phase-lock term: seed 1 chooses 1.966M and passes held-out with the
    quoted worst cases at omega 10-25; it ran the default procedure with the term at coefficient 1."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    sel = json.load(open(os.path.join(d, "hc-cvae-lock-s1", "selection.json")))
    assert sel["chosen"] == "hc-cvae-lock-s1-1.966M" and sel["passes_heldout"]
    assert sel["configs"] and all(c["phase_lock"] == {"coef": 1.0, "tau": 1.0} and c["first_omegas"] == []
                                  and c["omegas"] == [10.0, 15.0, 20.0, 25.0] for c in sel["configs"].values())
    _assert_walks_as_quoted(d, "hc-cvae-lock-s1", "| seed 1, phase-lock term | 1.966M | ", readme)


def test_the_pooled_halfcheetah_rate_and_its_two_try_arithmetic_are_the_stored_verdicts():
    """research/halfcheetah/seeds/README.md, when the outcome is decided: over every 4-value arm (summary.json, all
    but the 2-value ones) 7 of 29 runs trained to the end pass held-out; counting the 4-value runs screened off the
    cycle at 0.86M and stopped as failures, 7 of 46 (a screened run that went on under another name, its early
    checks copied there byte for byte, is counted once, judged); two tries and three of three as quoted."""
    import hashlib

    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    arms = json.load(open(os.path.join(d, "summary.json")))["arms"]
    four_value = [a for n, a in arms.items() if not n.startswith("two-value")]
    passed = sum(a["passes_heldout"] for a in four_value)
    trained = sum(a["of"] for a in four_value)
    rows = json.load(open(os.path.join(d, "early-check", "early_check.json")))["rows"]

    def digest(run: str) -> str:
        with open(os.path.join(d, "early-check", f"eval_{run}-0.860M.csv"), "rb") as f:
            return hashlib.sha256(f.read()).hexdigest()

    judged = {digest(r["run"]) for r in rows if r["at"] == "0.860M" and r["passes_heldout"] is not None}
    stopped = [r["run"] for r in rows if r["at"] == "0.860M" and r["passes_heldout"] is None
               and not r["on_top_cycle"] and r["run"].startswith("hc-cvae-") and not r["run"].startswith("hc-cvae-2v-")
               and digest(r["run"]) not in judged]
    assert "hc-cvae-feet5-early-s1003" not in stopped  # it went on, judged as hc-cvae-feet5then*-s1003
    words = {17: "seventeen", 18: "eighteen", 19: "nineteen", 20: "twenty"}
    n = trained + len(stopped)
    p, q = passed / trained, passed / n
    two_p, two_q = 1 - (1 - p) ** 2, 1 - (1 - q) ** 2
    text = " ".join(open(os.path.join(d, "README.md")).read().split())
    for quoted in (f"{passed} of {trained} runs trained to the end pass held-out",
                   f"{passed} of the {trained} trained to the end, {p:.0%}".replace("%", " %"),
                   f"{passed} of {n} counting the {words[len(stopped)]} runs screened off the cycle at 0.86M and "
                   f"stopped as failures, {q:.0%}".replace("%", " %"),
                   f"1 - ({trained - passed}/{trained})^2 = {two_p:.0%} (1 - ({n - passed}/{n})^2 = {two_q:.0%})"
                   .replace("%", " %"),
                   f"three of three about 1 time in {round(1 / two_p ** 3)} (1 in {round(1 / two_q ** 3)})"):
        assert quoted in text, quoted


def test_the_screen_choosing_the_coefficient_is_4_of_6_seeds_and_1_of_2_on_the_seeds_that_test_it():
    """research/halfcheetah/seeds/README.md, the screen chooses the coefficient: each run of the rule's arm went on
    at 3 where its 0.86M check was on the cycle and at 3.5 where it was off (restarts 1003 and 1004, the last
    attempts); seeds 5 and 6 are off the cycle at their screens and their restarts 1005 and 1006 on it; restart 1006
    passes with the quoted worst cases, every held-out episode within 2 % of the cycle, and 1005 fails (0 of 6,
    slopes 0.26-0.78, none monotonic, worst case 24-511, one above the walk bar), leaving the cycle at 1.11M; the
    rule is 4 of 6."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    arm = json.load(open(os.path.join(d, "screen-chooses", "summary.json")))["arms"]["screen-chooses-3-on-3.5-off"]
    assert (arm["passes_heldout"], arm["of"]) == (4, 6)
    early = {(r["run"], r["at"]): r["on_top_cycle"]
             for r in json.load(open(os.path.join(d, "early-check", "early_check.json")))["rows"]}
    for run in arm["runs"]:
        then = {c["phase_lock"]["then"] for c in json.load(open(os.path.join(d, run, "selection.json")))
                ["configs"].values()}
        assert then == {3.0 if early[(run, "0.860M")] else 3.5}, run
    assert not early[("hc-cvae-feet5then3-s5", "0.860M")] and not early[("hc-cvae-feet5then3-s6", "0.860M")]
    sel = json.load(open(os.path.join(d, "hc-cvae-feet5then3-s1006", "selection.json")))
    assert sel["chosen"] == "hc-cvae-feet5then3-s1006-1.999M" and sel["passes_heldout"]
    assert all(c["seed"] == 1006 for c in sel["configs"].values())
    rows = json.load(open(os.path.join(d, "hc-cvae-feet5then3-s1006", "check.json")))["runs"]
    assert sum(r["passes"] for r in rows if r["label"].endswith("-r2")) == 4
    _assert_walks_as_quoted(d, "hc-cvae-feet5then3-s1006",
                            "| seed 6 (restart 1006), feet term 5 up to the screen, 3 after | 1.999M | ", readme)
    with open(os.path.join(d, "hc-cvae-feet5then3-s1006", "eval_hc-cvae-feet5then3-s1006-1.999M-ho.csv")) as f:
        assert all(abs(float(r["observed_omega"]) / float(r["cycle_omega"]) - 1) < 0.02 for r in csv.DictReader(f))
    rows, slopes = _one_failed_hc_run("phase-lock-5-feet-then-3", "hc-cvae-feet5then3-s1005")
    assert slopes == (0.26, 0.78) and not any(r["tracking"]["monotonic"] for r in rows)
    worst = [min(v["min_progress"] for w, v in r["per_omega"].items() if float(w) in (10, 15, 20, 25)) for r in rows]
    assert (round(min(worst)), round(max(worst))) == (24, 511) and sum(r["walks"] for r in rows) == 1
    after = {}
    for r in json.load(open(os.path.join(d, "after-switch", "after_switch.json")))["rows"]:
        after.setdefault(r["run"], []).append((r["at"], r["on_top_cycle"]))
    assert [on for _, on in sorted(after["hc-cvae-feet5then3-s1005"])] == [True, False, False, False]
    assert [on for _, on in sorted(after["hc-cvae-feet5then3-s1006"])] == [True, True, False, True]


def test_the_feet_term_at_3_5_after_the_screen_passes_both_restarts_of_seeds_5_and_6_and_is_4_of_6():
    """research/halfcheetah/seeds/README.md, the screen chooses the coefficient: restarts 1005 and 1006 at 3.5
    choose 1.597M and 1.966M and pass held-out with the quoted worst cases, every held-out episode within 1 % of the
    cycle; each went on from the same restart's 0.86M checkpoint at 3 (its log is that run's through update 210 and
    parts at 211); the arm at 3.5 is 4 of 6 seeds."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    arm = json.load(open(os.path.join(d, "summary.json")))["arms"]["phase-lock-5-feet-then-3.5"]
    assert (arm["passes_heldout"], arm["of"]) == (4, 6)
    for seed, chosen, both in ((5, "1.597M", 2), (6, "1.966M", 6)):
        run = f"hc-cvae-feet5then3.5-s100{seed}"
        sel = json.load(open(os.path.join(d, run, "selection.json")))
        assert sel["chosen"] == f"{run}-{chosen}" and sel["passes_heldout"], run
        assert all(c["phase_lock"]["then"] == 3.5 and c["seed"] == 1000 + seed for c in sel["configs"].values())
        rows = json.load(open(os.path.join(d, run, "check.json")))["runs"]
        assert sum(r["passes"] for r in rows if r["label"].endswith("-r2")) == both, run
        _assert_walks_as_quoted(d, run, f"| seed {seed} (restart 100{seed}), feet term 5 up to the screen, 3.5 after "
                                f"| {chosen} | ", readme)
        with open(os.path.join(d, run, f"eval_{run}-{chosen}-ho.csv")) as f:
            assert all(abs(float(r["observed_omega"]) / float(r["cycle_omega"]) - 1) < 0.01 for r in csv.DictReader(f))
        _parts_at_the_switch(d, run, f"hc-cvae-feet5then3-s100{seed}")


def test_the_two_value_cvae_with_the_feet_term_at_3_5_after_the_screen_is_0_of_3():
    """research/halfcheetah/seeds/README.md, the 2-value CVAE with the feet term: seed 2 (on the cycle at its
    screen) and restarts 1001 and 1003 (off it) all fail; seed 2 steps at the cycle at omega 25 on every candidate
    and too slowly there; restart 1003 passes both selection stages and, held-out, steps within 0.6 % of the cycle
    at every omega with the quoted worst cases, two of them under the walk bar; the arm is 0 of 3."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = " ".join(open(os.path.join(d, "README.md")).read().split())
    arm = json.load(open(os.path.join(d, "summary.json")))["arms"]["two-value-feet-then-3.5"]
    assert (arm["passes_heldout"], arm["of"]) == (0, 3)
    for seed in (2, 1001, 1003):
        run = f"hc-cvae-2v-feet5then3.5-s{seed}"
        sel = json.load(open(os.path.join(d, run, "selection.json")))
        assert not sel["passes_heldout"], run
        assert sel["configs"] and all(
            c["seed"] == seed and c["omegas"] == [10.0, 25.0] and c["phase_lock"] == {
                "coef": 5.0, "tau": 1.0, "signal": "feet", "until": 0.43, "then": 3.5} for c in sel["configs"].values())
    rows = json.load(open(os.path.join(d, "hc-cvae-2v-feet5then3.5-s2", "check.json")))["runs"]
    assert len(rows) == 6 and not any(r["passes"] for r in rows)
    assert all(abs(r["per_omega"]["25.0"]["observed_omega"] / r["per_omega"]["25.0"]["cycle_omega"] - 1) < 0.01
               for r in rows)
    low = sorted(round(r["per_omega"]["25.0"]["min_progress"]) for r in rows)
    assert (low[0], low[-1], sum(v < 500 for v in low)) == (333, 588, 5)
    assert f"worst-case progress {low[0]}-{low[-1]} at omega 25, under 500 on five" in readme
    sel = json.load(open(os.path.join(d, "hc-cvae-2v-feet5then3.5-s1003", "selection.json")))
    assert sel["chosen"] == "hc-cvae-2v-feet5then3.5-s1003-1.999M"
    held = json.load(open(os.path.join(d, "hc-cvae-2v-feet5then3.5-s1003", "heldout.json")))["runs"][0]
    assert held["tracking"]["monotonic"] and round(held["tracking"]["slope_vs_cycle"], 2) == 1.0
    worst = [round(v["min_progress"]) for v in held["per_omega"].values()]
    assert [w for w, v in zip(held["per_omega"], worst) if v < 500] == ["10.0", "20.0"]
    assert "worst case " + " / ".join(f"{w:,}" for w in worst) + " at omega 10-25" in readme
    run = "hc-cvae-2v-feet5then3.5-s1003"
    with open(os.path.join(d, run, f"eval_{run}-1.999M-ho.csv")) as f:
        assert all(abs(float(r["observed_omega"]) / float(r["cycle_omega"]) - 1) < 0.006 for r in csv.DictReader(f))
    screen = json.load(open(os.path.join(d, "screens", "hc-cvae-2v-feet5then3.5-s2.json")))
    assert screen["chosen"] == "seed2" and [a["on_cycle"] for a in screen["attempts"]] == [True]


def test_the_two_value_cvae_at_2_5_after_the_screen_passes_on_seed_2_and_fails_on_restart_1003():
    """research/halfcheetah/seeds/README.md, 2.5 after the screen on the two 2-value runs whose lock carried: each
    is the same run at 3.5 to 0.86M (its log through update 210) and parts at 211; seed 2 chooses 1.475M and
    passes held-out with the quoted worst cases, every held-out episode within 2 % of the cycle; restart 1003
    fails, 0 of 6 candidates walking, each monotonic on the cycle."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    for seed in (2, 1003):
        run = f"hc-cvae-2v-feet5then2.5-s{seed}"
        cfgs = json.load(open(os.path.join(d, run, "selection.json")))["configs"]
        assert cfgs and all(c["seed"] == seed and c["omegas"] == [10.0, 25.0] and c["phase_lock"]["then"] == 2.5
                            for c in cfgs.values()), run
        _parts_at_the_switch(d, run, f"hc-cvae-2v-feet5then3.5-s{seed}")
    run = "hc-cvae-2v-feet5then2.5-s2"
    sel = json.load(open(os.path.join(d, run, "selection.json")))
    assert sel["chosen"] == f"{run}-1.475M" and sel["passes_heldout"]
    _assert_walks_as_quoted(d, run, "| seed 2, 2-value p(omega) {10, 25}, feet term 5 up to the screen, 2.5 after "
                            "| 1.475M | ", readme)
    with open(os.path.join(d, run, f"eval_{run}-1.475M-ho.csv")) as f:
        assert all(abs(float(r["observed_omega"]) / float(r["cycle_omega"]) - 1) < 0.02 for r in csv.DictReader(f))
    rows = json.load(open(os.path.join(d, "hc-cvae-2v-feet5then2.5-s1003", "check.json")))["runs"]
    assert len(rows) == 6 and not any(r["walks"] for r in rows)
    assert sum(r["tracking"]["monotonic"] for r in rows) == 5


def test_the_two_value_cvae_at_2_5_after_the_screen_passes_on_4_of_6_seeds():
    """research/halfcheetah/seeds/README.md, the 2.5 arm on fresh seeds 4, 5 and 6: each trained from the first
    update with the screen; seeds 4 and 5 go on at their screens, seed 6 stops and its restart 1006 goes on; seed 5
    (1.475M) and restart 1006 (1.597M) pass held-out with the quoted worst cases, seed 4 chooses nothing; the arm,
    with seeds 1-3 through the forks, is 4 of 6 seeds, and every passing family steps within 1 % of the cycle at
    the trained omegas, held-out."""
    d = os.path.join(RESEARCH, "halfcheetah", "seeds")
    readme = open(os.path.join(d, "README.md")).read()
    for seed, chosen in ((4, "seed4"), (5, "seed5"), (6, "seed1006")):
        screen = json.load(open(os.path.join(d, "screens", f"hc-cvae-2v-feet5then2.5-s{seed}.json")))
        assert screen["chosen"] == chosen and screen["attempts"][0]["on_cycle"] == (seed != 6)
        assert next(a for a in screen["attempts"] if a["run"] == chosen)["phase_lock_then"] == 2.5
    for run, chosen, name in (("hc-cvae-2v-feet5then2.5-s5", "1.475M", "seed 5"),
                              ("hc-cvae-2v-feet5then2.5-s1006", "1.597M", "seed 6 (restart 1006)")):
        sel = json.load(open(os.path.join(d, run, "selection.json")))
        assert sel["chosen"] == f"{run}-{chosen}" and sel["passes_heldout"]
        assert all(c["omegas"] == [10.0, 25.0] and c["phase_lock"]["then"] == 2.5 for c in sel["configs"].values())
        _assert_walks_as_quoted(d, run, f"| {name}, 2-value p(omega) {{10, 25}}, feet term 5 up to the screen, "
                                f"2.5 after | {chosen} | ", readme)
        with open(os.path.join(d, run, f"eval_{run}-{chosen}-ho.csv")) as f:
            assert all(abs(float(r["observed_omega"]) / float(r["cycle_omega"]) - 1) < 0.01
                       for r in csv.DictReader(f) if float(r["omega"]) in (10.0, 25.0))
    sel = json.load(open(os.path.join(d, "hc-cvae-2v-feet5then2.5-s4", "selection.json")))
    assert sel["chosen"] is None and not sel["passes_heldout"]
    arm = json.load(open(os.path.join(d, "summary.json")))["arms"]["two-value-feet-then-2.5"]
    assert (arm["passes_heldout"], arm["of"]) == (4, 6)
    assert "**At 2.5 after the screen the 2-value arm is 4 of 6** (22-96 %" in readme
