"""The side-by-side reward and torque report: per controller and omega, means with 95 % CIs over seeds,
figures, each controller's provenance, and a plain verdict on the thesis's claims."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from cpgbench import plots
from cpgbench.io import atomic_write_json, atomic_write_text
from cpgbench.stats import mean_ci, tracking

METRICS = (("progress_return", "progress"), ("total_return", "env return"), ("distance_x", "distance (m)"),
           ("observed_omega", "observed omega"), ("omega_error", "rel. error vs cycle"),
           ("mean_abs_torque", "mean |tau|"), ("mean_sq_torque", "mean tau^2"), ("mean_power", "power (W)"),
           ("cost_of_transport", "CoT"), ("fell", "falls"))


def _table(recs: Sequence[dict]) -> dict:
    out = {}
    for w in sorted({r["omega"] for r in recs}):
        rw = [r for r in recs if r["omega"] == w]
        row = {}
        for key, _ in METRICS:
            if key == "fell":
                row[key] = [int(sum(r["fell"] for r in rw)), len(rw)]
            elif key == "omega_error":
                row[key] = mean_ci([abs(r["observed_omega"] - r["cycle_omega"]) / r["cycle_omega"] for r in rw])
            else:
                row[key] = mean_ci([r[key] for r in rw])
        row["flag"] = rw[0].get("flag", "")
        out[str(w)] = row
    return out


def _fmt(v) -> str:
    if isinstance(v, list) and len(v) == 2 and isinstance(v[0], int):
        return f"{v[0]}/{v[1]}"
    m, h = v
    if not np.isfinite(m):
        return "n/a"
    return f"{m:.3g} ± {h:.2g}" if h else f"{m:.3g}"


def build_report(entries: dict[str, dict], out: str) -> dict:
    """``entries``: name -> {"describe": ..., "records": [...], "trained": [...], "control": ...}."""
    os.makedirs(out, exist_ok=True)
    data = {"controllers": {}}
    md = ["# Side-by-side report: reward and torque", ""]
    for name, e in entries.items():
        tab = _table(e["records"])
        trk = tracking(e["records"], e.get("trained", ()))
        eff = [r["mean_power"] / r["progress_return"] for r in e["records"] if r["progress_return"] > 0]
        data["controllers"][name] = {"describe": e["describe"], "table": tab, "tracking": trk,
                                     "power_per_progress": mean_ci(eff)}
        d = e["describe"]
        md += [f"## {name}", "", f"- file: `{d.get('file', d.get('provenance', {}).get('file', '?'))}`",
               f"- control: {e['control']}; trained omegas: {list(e.get('trained', ())) or 'continuous/none'}",
               f"- tracking: slope of observed vs cycle_omega {trk['slope_vs_cycle']:.2f}, monotonic "
               f"{trk['monotonic']}, mean rel. error vs cycle_omega (trained) "
               f"{trk.get('rel_err_cycle_trained', float('nan')):.1%}", ""]
        md.append("| omega | " + " | ".join(lbl for _, lbl in METRICS) + " | note |")
        md.append("|" + "---|" * (len(METRICS) + 2))
        for w, row in tab.items():
            md.append(f"| {w} | " + " | ".join(_fmt(row[k]) for k, _ in METRICS) + f" | {row['flag']} |")
        md.append("")
    md += ["## The thesis's claims against these numbers", ""]
    claims = []
    torque = {n: c for n, c in data["controllers"].items()}
    pos = [n for n, e in entries.items() if e["control"] == "position"]
    trq = [n for n, e in entries.items() if e["control"] == "torque"]
    if pos and trq:
        for a in trq:
            for b in pos:
                pa, pb = torque[a]["power_per_progress"][0], torque[b]["power_per_progress"][0]
                ca = np.nanmean([r["cost_of_transport"] for r in entries[a]["records"]])
                cb = np.nanmean([r["cost_of_transport"] for r in entries[b]["records"]])
                ta = np.mean([r["mean_abs_torque"] for r in entries[a]["records"]])
                tb = np.mean([r["mean_abs_torque"] for r in entries[b]["records"]])
                eff = "supported" if pa < pb and ca < cb else ("mixed" if pa < pb or ca < cb else "not supported")
                claims.append(f"- *The learned policy is more power-efficient than the CPG* ({a} vs {b}): mean "
                              f"mechanical power per unit progress {pa:.3g} vs {pb:.3g}, cost of transport "
                              f"{ca:.3g} vs {cb:.3g} (means over the omegas): **{eff}**.")
                less = "supported" if ta < tb else "not supported"
                claims.append(f"- *The learned policy uses less torque than the CPG* ({a} vs {b}): mean |tau| "
                              f"{ta:.3g} vs {tb:.3g} N·m: **{less}**.")
    for n in trq:
        if entries[n]["describe"].get("config", {}).get("variant") == "cvae":
            s = torque[n]["tracking"]["slope_vs_cycle"]
            verdict = "supported" if s >= 0.5 and torque[n]["tracking"]["monotonic"] else "not supported"
            claims.append(f"- *The CVAE tracks omega* ({n}): slope {s:.2f} of observed vs cycle_omega "
                          f"(1 = perfect, 0 = one fixed gait): **{verdict}**.")
    md += claims or ["- (no claim applies to this set of controllers)"]
    data["claims"] = claims
    figs = _figures(entries, out)
    md += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figs]
    atomic_write_text(os.path.join(out, "report.md"), "\n".join(md) + "\n")
    atomic_write_json(os.path.join(out, "report.json"), data)
    return data


def _figures(entries: dict[str, dict], out: str) -> list[str]:
    import matplotlib.pyplot as plt

    names = []
    for key, ylabel, fname in (("progress_return", "progress return", "progress_vs_omega.png"),
                               ("mean_abs_torque", "mean |torque| (N·m)", "torque_vs_omega.png")):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for i, (n, e) in enumerate(entries.items()):
            ws = sorted({r["omega"] for r in e["records"]})
            mc = [mean_ci([r[key] for r in e["records"] if r["omega"] == w]) for w in ws]
            ax.errorbar(ws, [m for m, _ in mc], yerr=[h for _, h in mc], fmt="o-", capsize=3, label=n, color=f"C{i}")
        ax.set_xlabel("omega (rad/s)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8)
        fig.tight_layout()
        plots.save(fig, os.path.join(out, fname))
        names.append(fname)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for i, (n, e) in enumerate(entries.items()):
        ax.scatter([r["progress_return"] for r in e["records"]], [r["mean_power"] for r in e["records"]],
                   label=n, color=f"C{i}", s=14)
    ax.set_xlabel("progress return")
    ax.set_ylabel("mean mechanical power (W)")
    ax.set_title("efficiency: power vs progress")
    ax.legend(fontsize=8)
    fig.tight_layout()
    plots.save(fig, os.path.join(out, "power_vs_progress.png"))
    names.append("power_vs_progress.png")
    for i, (n, e) in enumerate(entries.items()):
        for w in (min(r["omega"] for r in e["records"]), max(r["omega"] for r in e["records"])):
            rec = next((r for r in e["records"] if r["omega"] == w and "trace" in r), None)
            if rec is not None:
                fname = f"gait_{i}_omega{w:g}.png"
                plots.gait_diagram(rec["trace"], os.path.join(out, fname), f"{n}, omega={w:g}")
                names.append(fname)
    return names
