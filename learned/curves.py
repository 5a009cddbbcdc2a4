"""What a training curve did: the peak of a progress.csv column, where it came, and where the run ended.

Clock-recipe runs often walk best part-way through and then lose it once the intrinsic term reaches full
weight; ``peak_and_final`` puts that in numbers (peak, the step and intrinsic weight at the peak, the final
value, and the final value as a share of the peak) from the trainer's own progress.csv.
"""

from __future__ import annotations

import csv
import math
import os

from cpgbench.errors import CpgbenchError


def read_curve(path: str, column: str) -> list[tuple[int, float, float]]:
    """(timesteps, value, intrinsic_weight) per logged update, skipping rows where ``column`` is not a number
    yet (no episode finished); ``path`` is a run directory or its progress.csv."""
    if os.path.isdir(path):
        path = os.path.join(path, "progress.csv")
    if not os.path.exists(path):
        raise CpgbenchError(f"no progress.csv at {path}")
    with open(path) as f:
        reader = csv.DictReader(f)
        for need in ("timesteps", column):
            if need not in (reader.fieldnames or []):
                raise CpgbenchError(f"{path} has no column {need!r}")
        try:  # an empty cell (a column added after the run began: read back as missing) counts as not a number
            rows = [(int(float(r["timesteps"])), float(r[column] or "nan"), float(r.get("intrinsic_weight") or "nan"))
                    for r in reader]
        except ValueError as exc:
            raise CpgbenchError(f"{path}: a non-numeric {column!r} or 'timesteps' cell ({exc})") from None
    rows = [r for r in rows if math.isfinite(r[1])]
    if not rows:
        raise CpgbenchError(f"{path} has no finite {column!r} values yet")
    return rows


def peak_and_final(rows: list[tuple[int, float, float]], window: int = 1) -> dict:
    """Peak and final of a curve, each the mean over ``window`` consecutive rows (1 = the raw rows)."""
    if window < 1 or window > len(rows):
        raise CpgbenchError(f"window must lie in [1, {len(rows)}], got {window}")
    vals = [sum(v for _, v, _ in rows[i:i + window]) / window for i in range(len(rows) - window + 1)]
    i = max(range(len(vals)), key=vals.__getitem__)
    end = i + window - 1
    peak, final = vals[i], vals[-1]
    return {"peak": peak, "peak_at": rows[end][0], "weight_at_peak": rows[end][2], "final": final,
            "final_at": rows[-1][0], "final_over_peak": final / peak if peak > 0 else float("nan")}
