"""Checkpoint selection: the rule on hand-made check rows."""

import os

import pytest

from cpgbench.errors import CpgbenchError
from learned.analysis import row_from_json
from learned.selection import (
    choose,
    clopper_pearson,
    failure_modes,
    kept_candidates,
    merge_stages,
    summary_row,
    worst_progress,
)

W = (10.0, 15.0, 20.0, 25.0)
ZOO = os.path.join(os.path.dirname(__file__), "..", "zoo", "ablation")


def row(progress, passes, label="r"):
    return {"label": label, "checkpoint": f"{label}.pt", "timesteps": 1, "first_seed": 0, "seeds": 2,
            "per_omega": {w: {"min_progress": p} for w, p in zip(W, progress)},
            "tracking": {"slope_vs_cycle": 1.0, "monotonic": True},
            "walks": passes, "modulates": passes, "rotates": passes, "passes": passes}


def test_worst_progress_is_the_smallest_walk_omega_minimum():
    assert worst_progress(row([900, 600, 700, 800], True), W) == 600


def test_choose_takes_the_passing_candidate_with_the_largest_walking_margin():
    rows = [row([2000, 2000, 2000, 2000], False),  # walks best but fails a bar: never chosen
            row([900, 600, 700, 800], True),
            row([700, 800, 650, 990], True),       # margin 650 > 600
            row([650, 650, 650, 650], True)]       # ties with the one before: the earlier stays
    assert choose(rows, W) == 2
    assert choose(rows[:2], W) == 1


def test_choose_returns_none_when_nothing_passes():
    assert choose([row([900, 900, 900, 900], False)] * 3, W) is None
    assert choose([], W) is None


def test_summary_row_carries_the_verdicts_and_margin():
    s = summary_row(row([900, 600, 700, 800], True, "x"), W)
    assert s["worst_progress"] == 600 and s["passes"] and s["min_progress"][15.0] == 600 and s["label"] == "x"


def test_merge_stages_passes_only_through_every_stage_and_takes_the_worst_margin():
    a, b = row([900, 600, 700, 800], True), row([650, 900, 550, 990], True)
    m = merge_stages([a, b])
    assert m["passes"] and m["stage_passes"] == [True, True] and worst_progress(m, W) == 550 and m["seeds"] == 4
    assert worst_progress(a, W) == 600  # the stage rows are left as they were
    assert not merge_stages([a, row([900] * 4, False)])["passes"]
    skipped = merge_stages([row([900] * 4, False), None])  # failed stage 1, not checked in stage 2
    assert not skipped["passes"] and skipped["stage_passes"] == [False, None]
    # margins tie over both stages (550 each): the earlier; a candidate skipped in a stage never passes
    assert choose([merge_stages([a, b]), merge_stages([b, a]), merge_stages([row([2000] * 4, True), None])], W) == 0


def test_failure_modes_counts_each_failing_cell_once_in_its_first_mode():
    def cell(prog, falls, path, turn):
        return {"min_progress": prog, "falls": falls, "path_length": path, "abs_net_turn": turn}
    r = {"per_omega": {10.0: cell(900, 0, 25.0, 0.2),     # walks
                       15.0: cell(100, 1, 30.0, 3.0),     # fell (first mode, though it also veered)
                       20.0: cell(300, 0, 14.0, 2.0),     # veered: kept moving, turned past pi/2
                       25.0: cell(700, 1, 20.0, 0.1)}}    # enough progress but a fall: fails, fell
    r2 = {"per_omega": {10.0: cell(499.9, 0, 4.0, 0.3),  # short
                        15.0: cell(450, 0, 12.0, 1.5),    # other: moved, held the heading, too slow
                        20.0: cell(500, 0, 18.0, 0.4),    # exactly the bar: walks
                        25.0: cell(-50, 0, 9.0, 1.5708)}}  # veered before short
    f = failure_modes([r, r2], W)
    assert f["fails"]["modes"] == {"fell": 2, "veered": 2, "short": 1, "other": 1} and f["fails"]["cells"] == 6
    assert f["walks"]["cells"] == 2 and f["walks"]["median_path_m"] == 21.5
    assert f["fails"]["median_abs_turn_rad"] == pytest.approx((1.5 + 1.5708) / 2)
    only = failure_modes([r], (15.0, 20.0))  # just the omegas asked for
    assert only["walks"] == {"cells": 0, "median_path_m": None, "median_abs_turn_rad": None}
    assert only["fails"]["modes"] == {"fell": 1, "veered": 1, "short": 0, "other": 0}
    assert failure_modes([r], W, min_progress=950)["fails"]["cells"] == 4


def test_clopper_pearson_has_the_closed_forms_at_the_ends_and_the_tail_probabilities_between():
    import math

    assert clopper_pearson(0, 3) == (0.0, pytest.approx(1 - 0.025 ** (1 / 3)))  # (alpha/2)^(1/n) closed forms
    assert clopper_pearson(3, 3) == (pytest.approx(0.025 ** (1 / 3)), 1.0)
    lo, hi = clopper_pearson(7, 11)
    binom = lambda p, i: math.comb(11, i) * p**i * (1 - p) ** (11 - i)  # noqa: E731
    assert sum(binom(lo, i) for i in range(7, 12)) == pytest.approx(0.025)  # P(X >= 7 | lower) = alpha/2
    assert sum(binom(hi, i) for i in range(0, 8)) == pytest.approx(0.025)  # P(X <= 7 | upper) = alpha/2
    assert (round(lo, 2), round(hi, 2)) == (0.31, 0.89)  # README: 7 of 11, 95 % interval 31-89 %
    assert clopper_pearson(1, 3, confidence=0.5)[1] < clopper_pearson(1, 3)[1]
    with pytest.raises(ValueError, match="0 <= k <= n"):
        clopper_pearson(4, 3)


def test_the_gain_form_runs_at_3_5e6_fail_between_the_trained_omegas_by_veering():
    """zoo/ablation/README.md, session 22: of the stage-1 cells at omega 15 and 20 of the 39 candidates past 2e6
    steps, 56 miss the walk bar; none falls, 45 veer (|net turn| >= pi/2)."""
    import glob
    import json

    rows = [row_from_json(r) for f in sorted(glob.glob(os.path.join(ZOO, "selection-gain-3.5m", "*", "check.json")))
            for r in json.load(open(f))["runs"] if r["first_seed"] == 0 and r["timesteps"] > 2_000_000]
    f = failure_modes(rows, (15.0, 20.0))
    assert len(rows) == 39 and f["fails"]["cells"] == 56 and f["walks"]["cells"] == 22
    assert f["fails"]["modes"] == {"fell": 0, "veered": 45, "short": 8, "other": 3}
    assert round(f["fails"]["median_abs_turn_rad"], 2) == 2.70 and round(f["walks"]["median_abs_turn_rad"], 2) == 0.45


def _stored_selections(pattern: str) -> list[tuple[str, dict]]:
    """(path, selection.json) of each zoo/ablation/PATTERN/*/selection.json."""
    import glob
    import json

    return [(p, json.load(open(p))) for p in sorted(glob.glob(os.path.join(ZOO, pattern, "*", "selection.json")))]


def _window_configs(pattern: str, min_runs: int = 3):
    """(path, config) of every candidate of the stored selections zoo/ablation/PATTERN/*: at least ``min_runs``
    runs, each selected over the default window (6 candidates, two stages)."""
    from learned.config import TrainConfig

    selections = _stored_selections(pattern)
    assert len(selections) >= min_runs
    for p, sel in selections:
        assert len(sel["candidates"]) == 6 and sel["stages"] == 2, p
        for cfg in sel["configs"].values():
            yield p, TrainConfig.from_dict(cfg)


def _default_config(stored):
    """What `train_learned.py` gives without options for the stored config's env, variant, seed and env workers."""
    from learned.config import DEFAULT_RECIPE, table_defaults

    return table_defaults(stored.env_id, stored.variant, DEFAULT_RECIPE, seed=stored.seed, workers=stored.workers)


def test_the_shipped_selections_follow_the_rule():
    """Each selection in zoo/ablation: the rule applied to its stored check rows picks the stored choice, and
    the held-out verdict is the stored held-out check's."""
    import json

    selections = _stored_selections("selection*")
    assert len(selections) >= 10
    for p, sel in selections:
        d = os.path.dirname(p)
        rows = {r["label"]: row_from_json(r) for r in json.load(open(os.path.join(d, "check.json")))["runs"]}
        n = len(sel["selection_reset_seeds"]) // 2
        labels = [c["label"] for c in sel["candidates"]]
        suffix = [""] + [f"-r{2 * k}" for k in range(1, n)]
        merged = [merge_stages([rows.get(lab + s) for s in suffix]) for lab in labels]
        i = choose(merged, W)
        assert sel["chosen"] == (None if i is None else labels[i]), p
        held = json.load(open(os.path.join(d, "heldout.json")))["runs"]
        assert sel["passes_heldout"] == bool(held and held[0]["passes"]), p
        if held:
            assert held[0]["first_seed"] == sel["heldout_reset_seeds"][0] == 2 * n, p


def test_kept_candidates_are_the_last_kept_checkpoints_in_step_order(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    for steps in (1_999_000, 122_880, 1_474_560, 245_760):
        (tmp_path / "checkpoints" / f"step-{steps:09d}.pt").write_bytes(b"")
    (tmp_path / "checkpoints" / "notes.txt").write_text("")
    got = [os.path.basename(p) for p in kept_candidates(str(tmp_path), last=3)]
    assert got == ["step-000245760.pt", "step-001474560.pt", "step-001999000.pt"]
    assert len(kept_candidates(str(tmp_path), last=10)) == 4
    with pytest.raises(CpgbenchError, match="kept no checkpoints"):
        kept_candidates(str(tmp_path / "nope"))
    with pytest.raises(CpgbenchError, match="--last must be"):
        kept_candidates(str(tmp_path), last=0)


def test_the_default_procedures_runs_trained_with_the_default_config():
    """zoo/ablation/selection-default: the runs README 'The default procedure' reports were trained with what
    `train_learned.py` gives without options (the clock-fixed preset), up to the seed and the env workers."""
    for p, stored in _window_configs("selection-default"):
        assert stored == _default_config(stored), p


def test_the_runs_switched_to_the_clock_decoding_term_are_the_default_runs():
    """zoo/ablation/selection-decodeft: the default procedure's runs resumed at 2e6 steps with `--recipe
    clock-decode --timesteps 3500000 --resume --change clock_decode`: every candidate's config is the default's
    but for the budget and the clock-decoding term (README "Decoding the clock")."""
    import dataclasses

    for p, stored in _window_configs("selection-decodeft"):
        assert (stored.timesteps, stored.clock_decode) == (3_500_000, 1.0), p
        assert dataclasses.replace(stored, timesteps=2_000_000, clock_decode=0.0) == _default_config(stored), p


def test_the_gain_form_runs_are_the_clock_gain_preset_from_scratch():
    """zoo/ablation/selection-gain: `train_learned.py --recipe clock-gain --workers 0 --seed S` (session 21): every
    candidate's config is the preset's, which is the default's but for the clock-decoding term in its gain form."""
    import dataclasses

    from learned.config import table_defaults

    for p, stored in _window_configs("selection-gain"):
        assert stored == table_defaults(stored.env_id, stored.variant, "clock-gain", seed=stored.seed,
                                        workers=stored.workers), p
        assert dataclasses.replace(stored, clock_decode=0.0, clock_decode_form="penalty") == _default_config(stored)


def test_the_gain_form_runs_with_steering_practice_are_the_clock_gain_preset_with_a_target_angle():
    """zoo/ablation/selection-gainsteer: `train_learned.py --recipe clock-gain --target-angle 0.785 --workers 0
    --seed S` (session 23): every candidate's config is the clock-gain preset's but for the walk target's angle."""
    import dataclasses

    from learned.config import table_defaults

    for p, stored in _window_configs("selection-gainsteer"):
        assert stored.target_angle == 0.785, p
        assert dataclasses.replace(stored, target_angle=0.0) == table_defaults(
            stored.env_id, stored.variant, "clock-gain", seed=stored.seed, workers=stored.workers), p


def test_the_4_value_gain_form_runs_are_the_clock_gain_preset_over_four_omegas():
    """zoo/ablation/selection-4value: `train_learned.py --recipe clock-gain --omegas 10 15 20 25 --workers 0 --seed
    S` (session 24): every candidate's config is the clock-gain preset's but for p(omega) over four values."""
    import dataclasses

    from learned.config import table_defaults

    for p, stored in _window_configs("selection-4value", min_runs=4):
        assert tuple(stored.omegas) == (10.0, 15.0, 20.0, 25.0), p
        assert dataclasses.replace(stored, omegas=(10.0, 25.0)) == table_defaults(
            stored.env_id, stored.variant, "clock-gain", seed=stored.seed, workers=stored.workers), p


def _continued_configs(pattern: str, min_runs: int):
    """(path, config) of every candidate of the stored selections zoo/ablation/PATTERN/* of runs resumed from 2e6 to
    3.5e6 steps with `--timesteps 3500000 --resume`, checked to carry the budget of its segment (2e6 up to the
    resume, 3.5e6 after it) and returned with the budget set back to 2e6."""
    import dataclasses

    from learned.config import TrainConfig

    selections = _stored_selections(pattern)
    assert len(selections) >= min_runs
    for p, sel in selections:
        budgets = set()
        for label, cfg in sel["configs"].items():
            stored = TrainConfig.from_dict(cfg)
            budgets.add(stored.timesteps)
            steps = next(c["timesteps"] for c in sel["candidates"] if c["label"] == label)
            assert stored.timesteps == (2_000_000 if steps <= 2_000_000 else 3_500_000), (p, label)
            yield p, dataclasses.replace(stored, timesteps=2_000_000)
        assert 3_500_000 in budgets, p


def test_the_runs_continued_to_3_5e6_steps_are_the_default_runs():
    """zoo/ablation/selection-3.5m*: the default procedure's runs resumed with `--timesteps 3500000`: every
    candidate's config is the default's but for the step budget (2e6 up to the resume, 3.5e6 after it)."""
    for p, stored in _continued_configs("selection-3.5m*", min_runs=6):
        assert stored == _default_config(stored), p


def test_the_gain_form_runs_continued_to_3_5e6_steps_are_the_clock_gain_runs():
    """zoo/ablation/selection-gain-3.5m*: the clock-gain runs of session 21 resumed with `--recipe clock-gain
    --timesteps 3500000 --resume` (session 22): every candidate's config is the preset's but for the budget."""
    from learned.config import table_defaults

    for p, stored in _continued_configs("selection-gain-3.5m*", min_runs=6):
        assert stored == table_defaults(stored.env_id, stored.variant, "clock-gain", seed=stored.seed,
                                        workers=stored.workers), p


def test_the_stored_scoreboard_counts_the_stored_selections():
    """zoo/ablation/scoreboard.json (README "The default procedure", issue 6's scoreboard): each arm's held-out
    count and interval are those of the selection.json files it names, as they are stored now."""
    import json

    board = json.load(open(os.path.join(ZOO, "scoreboard.json")))
    assert "passes_heldout" not in board  # runs of several arms: counted per arm only
    assert len(board["arms"]) >= 8
    for arm, a in board["arms"].items():
        stored = [json.load(open(os.path.join(ZOO, r, "selection.json")))["passes_heldout"] for r in a["runs"]]
        assert (a["passes_heldout"], a["of"]) == (sum(stored), len(stored)), arm
        assert a["ci95"] == pytest.approx(list(clopper_pearson(sum(stored), len(stored)))), arm
    gain = board["arms"]["clock-gain, 2e6"]
    assert (gain["passes_heldout"], gain["of"]) == (1, 3) and gain["runs"][1].endswith("ant-cvae-gain-s13")
    default = board["arms"]["default, 2e6 (seeds 3-13, sessions 17-18)"]
    assert (default["passes_heldout"], default["of"]) == (7, 11)  # README: 7 of 11 seeds
    four = board["arms"]["clock-gain, 4-value p(omega), 2e6"]  # session 24: the bound
    assert (four["passes_heldout"], four["of"]) == (4, 4) and round(four["ci95"][0], 2) == 0.40


def test_with_four_trained_omegas_the_gain_form_walks_at_the_untrained_ones():
    """zoo/ablation/README.md, session 24: at the untrained omegas 12.5 / 17.5 / 22.5, the stage-1 cells of seeds 9,
    10 and 13 walk in 51 of 54 with a 4-value p(omega), against 29 of 54 with 2 values (18 of the 25 failing veer)."""
    import json

    def cells(run):
        files = [os.path.join(ZOO, run.format(s), "check.json") for s in (9, 10, 13)]
        rows = [row_from_json(r) for f in files for r in json.load(open(f))["runs"] if r["first_seed"] == 0]
        return failure_modes(rows, (12.5, 17.5, 22.5))

    two, four = cells("selection-gain/ant-cvae-gain-s{}"), cells("selection-4value/ant-cvae4-gain-s{}")
    assert (two["walks"]["cells"], two["fails"]["cells"], two["fails"]["modes"]["veered"]) == (29, 25, 18)
    assert (four["walks"]["cells"], four["fails"]["cells"]) == (51, 3)
