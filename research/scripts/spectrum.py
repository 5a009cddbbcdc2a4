#!/usr/bin/env python
"""Where a learned policy's motion and its encoded states sit in frequency, per omega: the spectral peak of the
actions and of s_t, and the share of each one's power within 1 rad/s of cycle_omega
(``learned.analysis.motion_spectrum``, one episode per omega).  A policy that walks with one gait
at every omega can still meet the clock through a small part of its motion, which the omega-conditioned
encoder turns into a full rotation; the action share tells the two apart where the touchdowns cannot say why.
For a clock recipe it also gives the share of the observation's (and the actions') variance that a function of
the clock's phase explains: what the clock-decoding term (``--clock-decode``) pays for.
Writes spectrum.json / .csv / .md / .png.

  python research/scripts/spectrum.py --checkpoint runs/a/checkpoint.pt runs/b/checkpoint.pt --label a b \
      --group passes fails --out DIR
"""

from __future__ import annotations

import argparse
import csv
import io
import os

import numpy as np
from cpgbench_scripts._cli import checkpoint_labels, load_controller, progress_bar, run

from learned.checks import fmt as _fmt  # noqa: E402

FIELDS = ("label", "group", "checkpoint", "timesteps", "omega", "cycle_omega", "steps", "action_peak",
          "action_share_cycle", "state_peak", "state_share_cycle", "action_phase_r2", "obs_phase_r2")


def markdown(rows: list[dict], omegas) -> str:
    """One line per checkpoint (action peak / share at the cycle per omega, then s_t's share, then the share of
    the observation's variance the clock's phase explains), and, when groups are given, one per group: the mean
    action share at the cycle and the mean observation share per omega over its checkpoints."""
    by = {}
    for r in rows:
        by.setdefault((r["label"], r["group"]), {})[r["omega"]] = r
    head = (["run", "group"] + [f"action peak rad/s / share @{w:g}" for w in omegas]
            + [f"s_t share @{w:g}" for w in omegas] + [f"obs R2 from clock phase @{w:g}" for w in omegas])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (label, group), per in by.items():
        lines.append("| " + " | ".join(
            [label, group] + [f"{_fmt(per[w]['action_peak'], '.1f')} / {_fmt(per[w]['action_share_cycle'], '.2f')}"
                              for w in omegas] + [_fmt(per[w]["state_share_cycle"], ".2f") for w in omegas]
            + [_fmt(per[w].get("obs_phase_r2", float("nan")), ".2f") for w in omegas]) + " |")
    groups = list(dict.fromkeys(r["group"] for r in rows if r["group"]))
    if not groups:
        return "\n".join(lines) + "\n"
    ghead = (["group", "runs"] + [f"mean action share @{w:g}" for w in omegas]
             + [f"mean obs R2 from clock phase @{w:g}" for w in omegas])
    glines = ["| " + " | ".join(ghead) + " |", "|" + "---|" * len(ghead)]
    for g in groups:
        rs = [r for r in rows if r["group"] == g]
        n = len({r["label"] for r in rs})
        glines.append("| " + " | ".join([g, str(n)] + [
            _fmt(float(np.nanmean([r[k] for r in rs if r["omega"] == w])), ".2f")
            for k in ("action_share_cycle", "obs_phase_r2") for w in omegas]) + " |")
    return "\n".join(glines) + "\n\n" + "\n".join(lines) + "\n"


def plot(rows: list[dict], omegas, path: str) -> None:
    import matplotlib.pyplot as plt

    from cpgbench.plots import save

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    groups = list(dict.fromkeys(r["group"] for r in rows))
    colors = {g: f"C{i}" for i, g in enumerate(groups)}
    for label in dict.fromkeys(r["label"] for r in rows):
        rs = sorted((r for r in rows if r["label"] == label), key=lambda r: r["omega"])
        g = rs[0]["group"]
        kw = {"color": colors[g], "alpha": 0.7, "marker": "o"}
        axes[0].plot([r["omega"] for r in rs], [r["action_share_cycle"] for r in rs], **kw)
        axes[1].plot([r["cycle_omega"] for r in rs], [r["action_peak"] for r in rs], **kw)
    for g in groups:
        axes[0].plot([], [], color=colors[g], marker="o", label=g or "runs")
    lim = [min(omegas) * 0.8, max(omegas) * 1.05]
    axes[1].plot(lim, lim, "k--", lw=0.8, label="peak = cycle_omega")
    axes[0].set(xlabel="omega", ylabel="share of action power within 1 rad/s of cycle_omega", ylim=(0, 1))
    axes[1].set(xlabel="cycle_omega (rad/s)", ylabel="action spectral peak (rad/s)")
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    save(fig, path)


def main(argv: list[str] | None = None) -> None:
    from cpgbench.errors import CpgbenchError, check_omegas
    from cpgbench.io import argv_line, atomic_write_json, atomic_write_text
    from learned.analysis import SHARE_HALF_WIDTH, motion_spectrum

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", nargs="+", required=True)
    ap.add_argument("--label", nargs="*", default=None, help="one name per checkpoint (default: its folder)")
    ap.add_argument("--group", nargs="*", default=None, help="one group name per checkpoint: adds a group table")
    ap.add_argument("--omegas", type=float, nargs="*", default=[10.0, 15.0, 20.0, 25.0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--skip", type=int, default=100, help="steps left out at the start of each episode")
    ap.add_argument("--seed", type=int, default=0, help="the reset seed of every episode")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    labels = checkpoint_labels(a.checkpoint, a.label, a.group)
    groups = a.group if a.group is not None else [""] * len(a.checkpoint)
    a.omegas = check_omegas(a.omegas)
    if a.skip < 0 or a.steps < a.skip + 8:
        raise CpgbenchError(f"need --skip >= 0 and --steps >= --skip + 8, got --steps {a.steps}, --skip {a.skip}")
    ctrls = [load_controller("learned", p) for p in a.checkpoint]  # fail on a bad file before any work
    os.makedirs(a.out, exist_ok=True)
    rows = []
    bar, _ = progress_bar(len(ctrls) * len(a.omegas), "spectrum")
    for label, group, path, ctrl in zip(labels, groups, a.checkpoint, ctrls):
        for w in a.omegas:
            r = motion_spectrum(ctrl, w, a.steps, a.skip, a.seed)
            rows.append({"label": label, "group": group, "checkpoint": path, "timesteps": ctrl.timesteps, **r})
            bar.update(1)
            bar.set_postfix(run=label, omega=w, share=f"{r['action_share_cycle']:.2f}")
    bar.close()
    args = {"omegas": a.omegas, "steps": a.steps, "skip": a.skip, "seed": a.seed, "half_width": SHARE_HALF_WIDTH}
    atomic_write_json(os.path.join(a.out, "spectrum.json"), {"command": argv_line(), **args, "rows": rows})
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=FIELDS, extrasaction="ignore")
    wr.writeheader()
    wr.writerows(rows)
    atomic_write_text(os.path.join(a.out, "spectrum.csv"), buf.getvalue())
    md = markdown(rows, a.omegas)
    atomic_write_text(os.path.join(a.out, "spectrum.md"),
                      f"Generated by `python {argv_line()}`\n\nOne episode per omega (reset seed {a.seed}, "
                      f"steps {a.skip}-{a.steps}); peak: where the actions' power (summed over joints, Hann window) "
                      "is largest above 2 rad/s; share: the part of it within 1 rad/s of cycle_omega; s_t share: the "
                      "same for the encoded states at the episode's omega; obs R2 from clock phase: the share of the "
                      "normalized observation's variance that a function of the clock's phase explains (4 harmonics, "
                      "fitted on the first half, scored on the second; `cpgbench.metrics.phase_explained`) "
                      "(`learned.analysis.motion_spectrum`)\n\n"
                      + md)
    plot(rows, a.omegas, os.path.join(a.out, "spectrum.png"))
    print(md)


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
