"""Checkpoint selection: the rule on hand-made check rows."""

from learned.selection import choose, summary_row, worst_progress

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
