"""Sensitivity of a controller to its low-level actuator (thesis Fig. 4.5), through the shared evaluator.

Each controller is perturbed the way its own low-level control is, under the same fixed force limit (the
robot's maximum torque per joint): for a position-controlled controller (the CPG) the sweep scales
``position_gain``, the PD stiffness; for a torque controller (the learned policy) it scales ``torque_scale``, the
actuator's strength (torque per unit of action), the torques clipped to the same limit (``torque_limit`` fixed
at the controller's own scale) — so both are seen against a mismatched actuator on the same axes.
``relative_progress`` = progress_return / mean progress_return at scale 1.0 for the same omega.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import evaluate


def default_scales(n: int = 13) -> list[float]:
    """Log-spaced over 0.1x..10x, including exactly 1.0 (n odd)."""
    return [float(x) for x in np.round(np.logspace(-1, 1, n), 6)]


def sweep(controller, scales: Sequence[float], omegas, seeds, steps: int, executor=None, progress=None) -> list[dict]:
    scales = [float(s) for s in scales]
    if not scales or any(not (s > 0) or not np.isfinite(s) for s in scales):
        raise CpgbenchError(f"gain scales must be positive numbers, got {scales}")
    if 1.0 not in scales:
        scales = sorted(scales + [1.0])
    kw = controller.env_kwargs()
    if kw.get("control") == "position":
        base, key = float(kw["position_gain"]), "position_gain"
    else:
        base, key = float(kw.get("torque_scale", 1.0)), "torque_scale"
    overrides = ([{key: base * s} for s in scales] if key == "position_gain"
                 else [{key: base * s, "torque_limit": base} for s in scales])  # the limit stays the robot's
    recs = evaluate(controller, omegas, seeds, steps, env_overrides=overrides, executor=executor, progress=progress)
    for r in recs:
        r["gain_scale"] = r[key] / base
        r["gain_kind"] = key
        r["torque_limit"] = 1.0 if key == "position_gain" else base
    for w in {r["omega"] for r in recs}:
        ref = np.mean([r["progress_return"] for r in recs if r["omega"] == w and r["gain_scale"] == 1.0])
        for r in recs:
            if r["omega"] == w:
                r["relative_progress"] = r["progress_return"] / ref if ref != 0 else float("nan")
    return recs


def summarize(recs: Sequence[dict], keep: float = 0.8) -> dict:
    """Per omega: range of mean relative progress over the sweep, and the interval of gain scales around 1.0
    over which the mean relative progress stays >= ``keep``."""
    out = {}
    for w in sorted({r["omega"] for r in recs}):
        scales = sorted({r["gain_scale"] for r in recs if r["omega"] == w})
        m = [np.mean([r["relative_progress"] for r in recs if r["omega"] == w and r["gain_scale"] == s])
             for s in scales]
        i = scales.index(1.0)
        lo = hi = i
        while lo > 0 and m[lo - 1] >= keep:
            lo -= 1
        while hi < len(scales) - 1 and m[hi + 1] >= keep:
            hi += 1
        out[str(w)] = {"relative_progress_min": float(np.min(m)), "relative_progress_max": float(np.max(m)),
                       f"scales_keeping_{int(keep * 100)}pct": [scales[lo], scales[hi]],
                       "relative_progress_by_scale": dict(zip(map(str, scales), map(float, m)))}
    return out
