"""Checkpoint selection: the rule on hand-made check rows."""

import os

import pytest

from cpgbench.errors import CpgbenchError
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
    assert (round(lo, 2), round(hi, 2)) == (0.31, 0.89)
    assert clopper_pearson(1, 3, confidence=0.5)[1] < clopper_pearson(1, 3)[1]
    with pytest.raises(ValueError, match="0 <= k <= n"):
        clopper_pearson(4, 3)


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
