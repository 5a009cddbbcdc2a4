"""Choosing one of a run's checkpoints, and judging the choice on reset seeds it was not chosen on.

A run trained with ``--keep-every`` leaves a checkpoint every N updates.  Each candidate is scored by
:func:`learned.analysis.check_run` on the *selection* reset seeds; :func:`choose` picks one by the fixed rule
below; the chosen checkpoint is then checked again on *held-out* reset seeds, and only that verdict counts.
The rule looks at the selection check alone, so the held-out check is an honest estimate of how the choice does.
With several selection *stages* (``select_checkpoint.py --stages K``) the candidates that pass one stage's reset
seeds are checked again on the next stage's; :func:`merge_stages` makes one row of each candidate's stages.
"""

from __future__ import annotations

import math
import os
import statistics

RULE = ("among the candidates that pass every bar on the selection reset seeds, the one with the largest "
        "worst-case progress over the walk omegas (ties: the earliest); when none passes, none is chosen")


DEFAULT_CANDIDATES = 6  # the last 6 kept checkpoints: with --recipe clock-fixed, 1.47M..2.0M steps of 2e6


def kept_candidates(run_dir: str, last: int = DEFAULT_CANDIDATES) -> list[str]:
    """The last ``last`` checkpoints a run kept (``train_learned.py --keep-every``: RUN/checkpoints/step-<steps>.pt,
    the 9-digit step count orders the names), oldest first; a one-line error when the run kept none."""
    from cpgbench.errors import CpgbenchError

    if last < 1:
        raise CpgbenchError(f"--last must be >= 1, got {last}")
    folder = os.path.join(run_dir, "checkpoints")
    names = sorted(f for f in os.listdir(folder) if f.startswith("step-") and f.endswith(".pt")) \
        if os.path.isdir(folder) else []
    if not names:
        raise CpgbenchError(f"{run_dir} kept no checkpoints (no {folder}/step-*.pt): train it with --keep-every")
    return [os.path.join(folder, f) for f in names[-last:]]


def worst_progress(row: dict, walk_omegas) -> float:
    """The smallest per-omega worst-case progress return over the walk omegas: the walking margin."""
    return float(min(row["per_omega"][float(w)]["min_progress"] for w in walk_omegas))


def choose(rows: list[dict], walk_omegas) -> int | None:
    """Index of the chosen candidate under :data:`RULE`, or ``None`` when no candidate passes."""
    best = None
    for i, r in enumerate(rows):
        if r["passes"] and (best is None or worst_progress(r, walk_omegas) > worst_progress(rows[best], walk_omegas)):
            best = i
    return best


def merge_stages(rows: list[dict | None]) -> dict:
    """One candidate's check rows over the selection stages (``None``: a stage it was not checked in, having
    failed an earlier one) as one row: it passes a bar only if checked and passing in every stage; its per-omega
    worst-case progress is the minimum over the stages it was checked in; the rest is the first stage's."""
    done = [r for r in rows if r is not None]
    out = dict(done[0])
    out["per_omega"] = {w: {**v, "min_progress": min(r["per_omega"][w]["min_progress"] for r in done)}
                        for w, v in done[0]["per_omega"].items()}
    for k in ("walks", "modulates", "rotates", "passes"):
        out[k] = len(done) == len(rows) and all(r[k] for r in done)
    out["stage_passes"] = [None if r is None else bool(r["passes"]) for r in rows]
    out["seeds"] = sum(r["seeds"] for r in done)
    return out


def summary_row(row: dict, walk_omegas) -> dict:
    """The numbers a selection table shows for one check row."""
    trk = row["tracking"]
    return {"label": row["label"], "checkpoint": row["checkpoint"], "timesteps": row["timesteps"],
            "first_seed": row["first_seed"], "seeds": row["seeds"],
            "min_progress": {float(w): row["per_omega"][float(w)]["min_progress"] for w in walk_omegas},
            "worst_progress": worst_progress(row, walk_omegas), "slope": trk.get("slope_vs_cycle"),
            "monotonic": bool(trk.get("monotonic")),
            **{k: bool(row[k]) for k in ("walks", "modulates", "rotates", "passes")},
            **({"stage_passes": row["stage_passes"]} if "stage_passes" in row else {})}


VEER_TURN = math.pi / 2  # rad: a cell whose mean |net turn| reaches this ends facing across or away from the target
SHORT_PATH = 10.0  # m: a cell whose mean path is shorter than this barely moved
FAILURE_MODES = ("fell", "veered", "short", "other")


def failure_modes(rows: list[dict], omegas, min_progress: float = 500.0) -> dict:
    """Why the cells (one check row at one omega) at ``omegas`` miss the walk bar (``min_progress`` on every
    reset seed, no fall).  Each failing cell counts once, in the first mode it shows: *fell* (a fall on any reset
    seed), *veered* (mean |net turn| >= :data:`VEER_TURN`: the gait goes on, off the target), *short* (mean path
    < :data:`SHORT_PATH`: barely moved) or *other* (kept the heading and moved, too slowly).  Returns, for the
    failing and the walking cells, the count, the count per mode (failing) and the median path and |net turn|."""
    from learned.analysis import walks_at

    cells = [r["per_omega"][float(w)] for r in rows for w in omegas]
    walks = [walks_at(v, min_progress) for v in cells]
    out = {}
    for kind in ("fails", "walks"):
        c = [v for v, ok in zip(cells, walks) if ok == (kind == "walks")]
        out[kind] = {"cells": len(c),
                     "median_path_m": statistics.median(v["path_length"] for v in c) if c else None,
                     "median_abs_turn_rad": statistics.median(v["abs_net_turn"] for v in c) if c else None}
    modes = dict.fromkeys(FAILURE_MODES, 0)
    for v in (v for v, ok in zip(cells, walks) if not ok):
        modes["fell" if v["falls"] else "veered" if v["abs_net_turn"] >= VEER_TURN
              else "short" if v["path_length"] < SHORT_PATH else "other"] += 1
    out["fails"]["modes"] = modes
    return out


def selection_plot(candidates: list[dict], chosen: int | None, heldout: dict | None, path: str, title: str,
                   min_progress: float = 500.0) -> None:
    """Worst-case progress and slope of each candidate over its timesteps (filled: passes), the chosen one
    circled, and its held-out worst-case progress as a star."""
    from cpgbench.plots import plt, save

    x = [c["timesteps"] / 1e6 for c in candidates]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot(x, [c["worst_progress"] for c in candidates], "-", color="C0", lw=1)
    for xi, c in zip(x, candidates):
        ax.plot(xi, c["worst_progress"], "o", color="C0", mfc="C0" if c["passes"] else "white")
    ax.axhline(min_progress, color="0.6", ls="--", lw=1)
    if chosen is not None:
        ax.plot(x[chosen], candidates[chosen]["worst_progress"], "o", ms=14, mfc="none", mec="C3",
                label="chosen")
        if heldout is not None:
            ax.plot(x[chosen], heldout["worst_progress"], "*", ms=14, color="C3",
                    label=f"chosen, held-out reset seeds ({'passes' if heldout['passes'] else 'fails'})")
        ax.legend(loc="lower left", fontsize=8)
    ax.set_xlabel("training steps (M)")
    ax.set_ylabel("worst-case progress over walk omegas (filled: passes)")
    ax2 = ax.twinx()
    ax2.plot(x, [c["slope"] for c in candidates], "s:", color="C2", ms=4)
    ax2.set_ylabel("slope of observed omega vs cycle_omega", color="C2")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save(fig, path)


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) two-sided interval for a pass rate from ``k`` passing runs of ``n``: the
    rates p at which P(X >= k) and P(X <= k) for X ~ Binomial(n, p) each reach (1 - confidence) / 2, found by
    bisection on the binomial CDF (no scipy).  (0, upper) for k = 0 and (lower, 1) for k = n."""
    if not 0 <= k <= n or n < 1:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    tail = (1.0 - confidence) / 2

    def cdf(j: int, p: float) -> float:  # P(X <= j)
        return sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(j + 1))

    def solve(f) -> float:  # the p in (0, 1) where the increasing f crosses 0
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
        return (lo + hi) / 2

    lower = 0.0 if k == 0 else solve(lambda p: (1 - cdf(k - 1, p)) - tail)  # P(X >= k) rises with p
    upper = 1.0 if k == n else solve(lambda p: tail - cdf(k, p))  # P(X <= k) falls with p
    return lower, upper
