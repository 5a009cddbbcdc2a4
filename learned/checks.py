"""Check rows of trained checkpoints, and their tables: what ``scripts/check_runs.py`` and
``scripts/select_checkpoint.py`` write.

:func:`check_row` runs :func:`learned.analysis.check_run` on one checkpoint and names the row (label, checkpoint,
recipe, form, steps, seed); :func:`markdown` is the per-run table (one row per check, every measured column),
:func:`group_markdown` the per-group one (e.g. the seeds of one training configuration: how many runs pass each
bar, means over the runs).
"""

from __future__ import annotations

import hashlib
import os

import numpy as np

# the modules whose code makes a check row's numbers and verdicts (besides the simulation itself)
CHECKER_SOURCES = ("learned/analysis.py", "learned/checks.py", "cpgbench/stats.py")


def checker_fingerprint() -> str:
    """sha256 over :data:`CHECKER_SOURCES`: a cached check row is reused only under the code that made it."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    h = hashlib.sha256()
    for rel in CHECKER_SOURCES:
        with open(os.path.join(root, rel), "rb") as f:
            h.update(rel.encode() + b"\0" + f.read())
    return h.hexdigest()


def file_sha256(path: str) -> str:
    """The sha256 of a file's bytes (a checkpoint: a cached check row names the exact file it checked)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def fmt(x: float | None, spec: str = ".0f") -> str:
    """``x`` formatted by ``spec``; a dash for a missing or NaN value."""
    return "—" if x is None or x != x else format(x, spec)


def _swap_cell(rows: list[dict] | None) -> str:
    if not rows:
        return "—"
    by: dict = {}
    for x in rows:
        by.setdefault(x["omega"], []).append(f"{x['mean_progress']:.0f}")
    return "; ".join(f"@{w:g}: {' / '.join(v)}" for w, v in by.items())


def markdown(rows: list[dict], walk_omegas) -> str:
    """One table row per check row: progress per walk omega, where the body went, falls, the tracking, the
    encoded rotation, the gait maps, the heading read-out, the conditioning swap and the three verdicts."""
    head = (["run", "recipe", "form", "steps"] + [f"progress @{w:g}" for w in walk_omegas]
            + ["path m / abs net turn rad @" + ", ".join(f"{w:g}" for w in walk_omegas), "falls", "slope",
               "monotonic", "err vs cycle (trained / untrained)", "encoded w / cycle (trained)",
               "action-map corr with trained @" + ", ".join(f"{w:g}" for w in walk_omegas),
               "heading R2 from s_t - c_t @" + ", ".join(f"{w:g}" for w in walk_omegas),
               "mean progress, encoder conditioned on own omega / each trained omega",
               "walks", "modulates", "rotates"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        po, trk = r["per_omega"], r["tracking"]
        rot = "; ".join(f"{v['mean_angular_velocity']:.1f} / {v['cycle_omega']:.1f}" for v in r["rotation"].values())
        cells = ([r["label"], r["recipe"], r["oscillator"], f"{r['timesteps'] / 1e6:.2f}M"]
                 + [fmt(po[w]["min_progress"]) for w in walk_omegas]
                 + ["; ".join(f"{fmt(po[w].get('path_length'))} / {fmt(po[w].get('abs_net_turn'), '.1f')}"
                              for w in walk_omegas),
                    str(sum(v["falls"] for v in po.values())), fmt(trk["slope_vs_cycle"], ".2f"),
                    "yes" if trk["monotonic"] else "no",
                    f"{fmt(100 * trk.get('rel_err_cycle_trained', float('nan')), '.1f')} % / "
                    f"{fmt(100 * trk.get('rel_err_cycle_untrained', float('nan')), '.1f')} %",
                    rot or "—",
                    "; ".join("/".join(fmt(c, ".2f") for c in r.get("gait_maps", {}).get(w, {}).values()) or "—"
                              for w in walk_omegas),
                    "; ".join(fmt(r["heading"][w]["r2_from_latent"], ".2f") for w in walk_omegas)
                    if r.get("heading") else "—",
                    _swap_cell(r.get("swap"))]
                 + ["yes" if r[k] else "**no**" for k in ("walks", "modulates", "rotates")])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def group_markdown(rows: list[dict], groups: list[str], walk_omegas) -> str:
    """One row per group (e.g. one training configuration over its seeds): how many runs pass each bar, and means
    over runs of the per-omega worst-case progress, the slope and the observed omega at the lowest and highest
    walk omega."""
    lo, hi = min(walk_omegas), max(walk_omegas)
    head = (["group", "runs"] + [f"mean min-progress @{w:g}" for w in walk_omegas]
            + ["falls", "mean slope", f"mean observed omega @{lo:g} / @{hi:g}", "walks", "modulates", "rotates",
               "passes"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in dict.fromkeys(groups):
        rs = [r for r, k in zip(rows, groups) if k == g]
        mean = lambda f, rs=rs: float(np.nanmean([f(r) for r in rs]))  # noqa: E731
        cells = ([g, ", ".join(r["label"] for r in rs)]
                 + [fmt(mean(lambda r, w=w: r["per_omega"][w]["min_progress"])) for w in walk_omegas]
                 + [str(sum(v["falls"] for r in rs for v in r["per_omega"].values())),
                    fmt(mean(lambda r: r["tracking"]["slope_vs_cycle"]), ".2f"),
                    f"{fmt(mean(lambda r: r['per_omega'][lo]['observed_omega']), '.1f')} / "
                    f"{fmt(mean(lambda r: r['per_omega'][hi]['observed_omega']), '.1f')}"]
                 + [f"{sum(r[k] for r in rs)} / {len(rs)}" for k in ("walks", "modulates", "rotates", "passes")])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def check_row(ctrl, path: str, label: str, omegas, seeds: int, crit, steps: int, ex, out: str,
              first_seed: int = 0, extra: dict | None = None, progress: bool = True) -> dict:
    """:func:`learned.analysis.check_run` of one checkpoint (with a progress bar unless ``progress`` is false),
    its records written to OUT/eval_<label>.csv; the row names the run (label, checkpoint, recipe, form, steps,
    seed, ``extra``)."""
    from tqdm import tqdm

    from cpgbench.evaluator import write_csv
    from learned.analysis import check_run

    bar = tqdm(total=len(set(omegas) | set(crit.walk_omegas)) * seeds, desc=f"check {label}", unit="ep",
               disable=not progress)

    def cb(_i, rec):
        bar.update(1)
        bar.set_postfix(omega=rec["omega"], progress=f"{rec['progress_return']:.0f}")

    res = check_run(ctrl, omegas, seeds, crit, steps, executor=ex, progress=cb, first_seed=first_seed)
    bar.close()
    write_csv(res.pop("records"), os.path.join(out, f"eval_{label}.csv"))
    res.update(label=label, checkpoint=path, recipe=ctrl.cfg.recipe, oscillator=ctrl.cfg.oscillator,
               timesteps=ctrl.timesteps, seed=ctrl.cfg.seed, **(extra or {}))
    return res
