"""The side-by-side reward and torque report: per controller and commanded omega, means with 95 % t-intervals
over reset seeds, each controller's oscillator cycle frequency beside the omega it was given, figures, each
controller's provenance, and a plain verdict on the thesis's claims with the evidence it rests on.

:func:`build_report` writes ``report.md`` (GitHub-flavoured markdown), ``report.json`` and the figures from
evaluator records; :func:`rebuild_report` writes them again from a report folder's stored ``eval_<name>.csv``
files and ``report.json``, without simulating, or (:func:`redraw_gait_traces`) running again only the episodes its
gait diagrams show."""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Collection, Sequence

import numpy as np

from cpgbench import plots
from cpgbench.errors import CpgbenchError
from cpgbench.io import atomic_write_json, atomic_write_text, read_json
from cpgbench.robots import CONTROL_DT
from cpgbench.stats import mean_ci, tracking

DASH = "—"
TRACE_RTOL = 1e-6  # an episode run again for its gait diagram: its progress return the stored one's to this
# (record key, column header, significant digits, scale): headers carry the units, cells only numbers
COLUMNS = (("cycle_omega", "cycle freq. (rad/s)", 4, 1.0), ("observed_omega", "observed gait freq. (rad/s)", 4, 1.0),
           ("omega_error", "error vs cycle (%)", 2, 100.0), ("progress_return", "progress return", 3, 1.0),
           ("total_return", "env return", 3, 1.0), ("distance_x", "distance x (m)", 3, 1.0),
           ("mean_abs_torque", "mean abs. torque (N·m)", 3, 1.0), ("mean_sq_torque", "mean sq. torque (N²·m²)", 3, 1.0),
           ("mean_power", "mech. power (W)", 3, 1.0), ("cost_of_transport", "cost of transport", 3, 1.0),
           ("fell", "falls", 0, 1.0))
METRICS = tuple(k for k, *_ in COLUMNS)  # the per-omega summaries report.json's tables hold
DASH_WHY = {"cycle_omega": "no oscillator, so no cycle frequency and no error against it",
            "omega_error": "no oscillator, so no cycle frequency and no error against it",
            "cost_of_transport": "undefined: the robot did not move forward (distance x <= 0) in any episode"}
TERMS = (
    "- *commanded omega*: the omega given to the controller. *cycle freq.*: the angular frequency the "
    "controller's own oscillator actually turns at (Eq. 2.1 as printed, the *thesis* form, turns at omega / r0; "
    "the *angular* form at about omega; both as their discrete map runs them). *observed gait freq.*: the stride "
    "angular frequency of the foot-contact pattern. *error vs cycle*: mean of |observed - cycle| / cycle.",
    "- *progress return*: the env's progress reward summed over the episode, i.e. the distance the body gained "
    f"toward the walk target (1 km straight ahead) divided by the control step ({CONTROL_DT:g} s): 1,000 is about "
    f"{1000 * CONTROL_DT:g} m. *env return*: the env's whole reward (alive + progress + electricity + "
    "joints-at-limit terms) summed over the episode.",
    "- *mean abs. torque*, *mean sq. torque*: over joints and steps. *mech. power*: sum over joints of "
    "|torque x joint velocity|, mean over steps. *cost of transport*: mechanical energy / (m g distance x). "
    "*falls*: episodes that ended in a fall before their last step; their other numbers cover the steps before "
    "the fall.",
)


# ---------------------------------------------------------------- numbers for people

def _decimals(x: float, sig: int) -> int:
    """Decimals that show ``x`` to ``sig`` significant digits (0 for numbers of ``sig`` digits or more)."""
    if x == 0 or not math.isfinite(x):
        return 0
    return max(0, sig - 1 - math.floor(math.log10(abs(x))))


def _fixed(x: float, d: int) -> str:
    s = f"{x:,.{d}f}"
    return s[1:] if s.startswith("-") and not s.strip("-0.,") else s  # no "-0.00"


def fmt_num(x, sig: int = 3) -> str:
    """A number for a table: thousands separators, ``sig`` significant digits (whole numbers from ``sig``
    digits on), "—" for NaN, None or infinity.  ``fmt_num(1370.4) == "1,370"``, ``fmt_num(12.14) == "12.1"``."""
    if x is None or not math.isfinite(float(x)):
        return DASH
    return _fixed(float(x), _decimals(float(x), sig))


def fmt_ci(mean, half, sig: int = 3) -> str:
    """``mean ± half``, both to the decimals of ``half`` at 2 significant digits but no finer than ``mean`` at
    ``sig``; "—" when the mean is not finite, the mean alone when there is no interval (one value).
    ``fmt_ci(1370.6, 12.3) == "1,371 ± 12"``, ``fmt_ci(12.14, 0.24) == "12.1 ± 0.2"``."""
    if mean is None or not math.isfinite(float(mean)):
        return DASH
    mean = float(mean)
    if half is None or not math.isfinite(float(half)) or half == 0:
        return fmt_num(mean, sig)
    half = float(half)
    d = _decimals(half, 2) if mean == 0 else min(_decimals(mean, sig), _decimals(half, 2))
    h = _fixed(half, d) if round(half, d) > 0 else f"<{10.0 ** -d:.{d}f}"
    return f"{_fixed(mean, d)} ± {h}"


def fmt_pct(fraction, sig: int = 2) -> str:
    """A fraction as a percentage: ``fmt_pct(0.000651) == "0.065 %"``; "—" for NaN."""
    if fraction is None or not math.isfinite(float(fraction)):
        return DASH
    return f"{fmt_num(100.0 * float(fraction), sig)} %"


def fmt_omegas(ws: Sequence[float]) -> str:
    return ", ".join(f"{float(w):g}" for w in ws)


def safe_name(name: str) -> str:
    """A controller name as it appears in a file name."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


# ---------------------------------------------------------------- the evidence

def budget(recs: Sequence[dict]) -> dict:
    """The grid the records cover: omegas, reset seeds, steps per episode, episodes (and per omega)."""
    ws = sorted({float(r["omega"]) for r in recs})
    per = [sum(1 for r in recs if r["omega"] == w) for w in ws]
    return {"omegas": ws, "seeds": sorted({int(r["seed"]) for r in recs}),
            "steps": sorted({int(r["steps"]) for r in recs}), "episodes": len(recs), "per_omega": sorted(set(per))}


def _steps_text(b: dict) -> str:
    s = b["steps"]
    return f"{s[0]:,} steps" if len(s) == 1 else f"{s[0]:,}-{s[-1]:,} steps"


def _seeds_text(b: dict) -> str:
    n = b["per_omega"]
    k = f"{n[0]}" if len(n) == 1 else f"{n[0]}-{n[-1]}"
    return f"{k} reset seed{'s' if n != [1] else ''}"


def budget_text(b: dict) -> str:
    """``"4 omegas x 3 reset seeds x 1,000 steps (12 episodes)"``."""
    return (f"{len(b['omegas'])} omega{'s' if len(b['omegas']) != 1 else ''} x {_seeds_text(b)} x "
            f"{_steps_text(b)} ({b['episodes']} episodes)")


def interval_note(b: dict) -> str:
    """The one line under each table that says what its ± is."""
    if b["per_omega"] == [1]:
        return f"One reset seed per omega, {_steps_text(b)}: single episodes, no interval."
    seeds = fmt_omegas(b["seeds"]) if len(b["seeds"]) <= 6 else f"{b['seeds'][0]}-{b['seeds'][-1]}"
    return (f"± : half-width of the 95 % t-interval of the mean over {_seeds_text(b)} ({seeds}), "
            f"{_steps_text(b)} ({b['steps'][-1] * CONTROL_DT:g} s) each.")


def _cycle(recs: Sequence[dict], w: float) -> float:
    v = [r["cycle_omega"] for r in recs if r["omega"] == w and math.isfinite(r["cycle_omega"])]
    return float(np.mean(v)) if v else float("nan")


def _table(recs: Sequence[dict]) -> dict:
    out = {}
    for w in sorted({r["omega"] for r in recs}):
        rw = [r for r in recs if r["omega"] == w]
        row = {"n": len(rw), "cycle_omega": _cycle(recs, w)}
        for key in METRICS:
            if key == "cycle_omega":
                continue
            if key == "fell":
                row[key] = [int(sum(r["fell"] for r in rw)), len(rw)]
            else:
                v = [abs(r["observed_omega"] - r["cycle_omega"]) / r["cycle_omega"] if key == "omega_error"
                     else r[key] for r in rw]
                row[key] = mean_ci(v)
                k = sum(math.isfinite(x) for x in v)
                if 0 < k < len(rw):  # the mean is over fewer episodes than the row's
                    row.setdefault("finite", {})[key] = k
        row["flag"] = rw[0].get("flag", "")
        out[str(float(w))] = row
    return out


def _cells(row: dict) -> list[str]:
    out = []
    for key, _, sig, scale in COLUMNS:
        v = row[key]
        if key == "fell":
            out.append(f"{v[0]} of {v[1]}")
        elif key == "cycle_omega":
            out.append(fmt_num(v, sig))
        else:
            k = row.get("finite", {}).get(key)
            out.append(fmt_ci(v[0] * scale, v[1] * scale, sig) + (f" (n = {k})" if k else ""))
    return out


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """GitHub-flavoured markdown table lines; a ``|`` inside a cell is escaped."""
    def line(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    if any(len(r) != len(header) for r in rows):
        raise CpgbenchError(f"a table row has other than {len(header)} cells")
    return [line(header), "|" + "---|" * len(header), *(line(r) for r in rows)]


def _omega_table(tab: dict, b: dict) -> list[str]:
    header = ["commanded omega (rad/s)", *(h for _, h, *_ in COLUMNS), "note"]
    rows = [[w, *_cells(row), row["flag"]] for w, row in tab.items()]
    md = md_table(header, rows) + ["", interval_note(b), ""]
    why = {}
    for row in rows:
        for (key, *_), cell in zip(COLUMNS, row[1:]):
            if cell == DASH:
                why.setdefault(DASH_WHY.get(key, "no finite value in any episode"), []).append(key)
    for text in why:
        md += [f"{DASH} : {text}.", ""]
    if any(row.get("finite") for row in tab.values()):
        md += ["(n = k): over the k episodes of the row with a finite value (the cost of transport needs distance "
               "x > 0).", ""]
    return md


# ---------------------------------------------------------------- per controller

def _variant(e: dict) -> str | None:
    return (e["describe"].get("config") or {}).get("variant")


def _no_cycle(recs: Sequence[dict]) -> bool:
    return not any(math.isfinite(r["cycle_omega"]) for r in recs)


def trained_text(e: dict, short: bool = False) -> str:
    """Where a controller was trained or optimized, in words: omegas, a U(lo, hi) range, or none."""
    cfg = e["describe"].get("config") or {}
    verb = "optimized" if e["control"] == "position" else "trained"
    if e.get("trained"):
        return fmt_omegas(e["trained"]) if short else f"{verb} at omega = {fmt_omegas(e['trained'])} rad/s"
    rng = cfg.get("omega_range")
    if rng:
        u = f"U({float(rng[0]):g}, {float(rng[1]):g})"
        return u if short else f"{verb} on omega drawn from {u} rad/s (a continuous p(omega))"
    if short:
        return "none"
    return "trained without omega (the MLP reference does not see it)" if _variant(e) == "mlp" \
        else "no training omegas recorded"


def oscillator_text(e: dict, short: bool = False) -> str:
    if _no_cycle(e["records"]):
        return "none" if short else "none (no cycle frequency)"
    cfg = e["describe"].get("config") or {}
    form, r0 = cfg.get("form") or cfg.get("oscillator"), cfg.get("r0")
    if short or form not in ("thesis", "angular"):
        return str(form or "?")
    r = f", r0 = {float(r0):g}" if r0 is not None else ""
    if form == "thesis":
        return f"Eq. 2.1 as printed (thesis form: turns at omega / r0{r})"
    return f"Eq. 2.1, angular form (turns at about omega{r})"


def _omega_blind(recs: Sequence[dict]) -> bool:
    """Every omega's episodes the same (a controller that ignores omega)."""
    ws = sorted({r["omega"] for r in recs})

    def key(w):
        return sorted((r["seed"], r["progress_return"], r["mean_abs_torque"]) for r in recs if r["omega"] == w)

    return len(ws) > 1 and all(key(w) == key(ws[0]) for w in ws)


def _made_by(d: dict) -> str:
    prov = d.get("provenance") or {}
    parts = [f"`{prov['command']}`"] if prov.get("command") else []
    if prov.get("git_commit"):
        parts.append(f"at commit {str(prov['git_commit'])[:7]}")
    if d.get("timesteps"):
        parts.append(f"({int(d['timesteps']):,} env steps of training)")
    elif prov.get("env_steps"):
        parts.append(f"({int(prov['env_steps']):,} env steps of optimization)")
    return " ".join(parts) or "not recorded"


def _tracking_text(trk: dict, e: dict, b: dict) -> str:
    s = trk["slope_vs_cycle"]
    if not math.isfinite(s):
        obs = np.mean([r["observed_omega"] for r in e["records"]])
        return (f"- gait tracking: no oscillator, so no cycle frequency to track; observed gait freq. "
                f"{fmt_num(obs)} rad/s on average over the {len(b['omegas'])} omegas")
    mono = {True: "yes", False: "no"}.get(trk["monotonic"], DASH)
    errs = []
    for k, where in (("trained", "at the trained omegas"), ("untrained", "at the other omegas" if e.get("trained")
                                                                     else "over the omegas")):
        if f"rel_err_cycle_{k}" in trk:
            errs.append(f"{fmt_pct(trk[f'rel_err_cycle_{k}'])} {where}")
    return (f"- gait tracking over the {len(b['omegas'])} omegas: slope {s:.2f} of observed gait freq. vs cycle "
            f"freq. (least squares over the per-omega means; 1 = steps at its oscillator's frequency, 0 = one fixed "
            f"gait); observed gait freq. rises with omega: {mono}; mean error vs cycle freq. {', '.join(errs)}")


def _section(name: str, e: dict, c: dict) -> list[str]:
    d, b = e["describe"], c["budget"]
    blind = "; so every omega's row below holds the same episodes" if _omega_blind(e["records"]) else ""
    return [f"## {name}", "",
            f"- file: `{d.get('file', (d.get('provenance') or {}).get('file', '?'))}`, made by {_made_by(d)}",
            f"- control: {e['control']}; {trained_text(e)}{blind}",
            f"- oscillator: {oscillator_text(e)}",
            _tracking_text(c["tracking"], e, b),
            f"- evidence: {budget_text(b)}", "",
            *_omega_table(c["table"], b)]


def _pooled(recs: Sequence[dict], key: str) -> float:
    v = [r[key] for r in recs if math.isfinite(r[key])]
    return float(np.mean(v)) if v else float("nan")


def _summary(entries: dict[str, dict], data: dict) -> list[str]:
    header = ["controller", "control", "trained / optimized at omega (rad/s)", "oscillator",
              "gait slope vs cycle freq.", "progress return", "mean abs. torque (N·m)", "mech. power (W)",
              "cost of transport", "falls"]
    rows = []
    for n, e in entries.items():
        recs, c = e["records"], data["controllers"][n]
        s = c["tracking"]["slope_vs_cycle"]
        rows.append([n, e["control"], trained_text(e, short=True), oscillator_text(e, short=True),
                     f"{s:.2f}" if math.isfinite(s) else DASH,
                     *(fmt_num(_pooled(recs, k)) for k in ("progress_return", "mean_abs_torque", "mean_power",
                                                           "cost_of_transport")),
                     f"{sum(bool(r['fell']) for r in recs)} of {len(recs)}"])
    return ["## Summary", "", *md_table(header, rows), "",
            "Means over all of a controller's episodes (every omega and reset seed; the grid is under each "
            "controller's name), without an interval: the omegas differ, so these episodes are not replicates. "
            "The per-omega tables below have the intervals.", ""]


# ---------------------------------------------------------------- the thesis's claims

def _evidence(entries: dict[str, dict], *names: str) -> str:
    bs = [budget(entries[n]["records"]) for n in names]
    texts = [f"{len(b['omegas'])} omegas x {_seeds_text(b)} x {_steps_text(b)}" for b in bs]
    if len(set(texts)) == 1:
        return f"{bs[0]['episodes']} episodes{' each' if len(names) > 1 else ''}: {texts[0]}"
    return "; ".join(f"{n}: {b['episodes']} episodes, {t}" for n, b, t in zip(names, bs, texts))


def _vs(a: float, b: float, sig: int = 3) -> str:
    return f"{fmt_num(a, sig)} vs {fmt_num(b, sig)}"


def _efficiency_claims(entries: dict[str, dict], data: dict, trq: list[str], pos: list[str]):
    eff_rows, trq_rows, claims = [], [], []
    for a in trq:
        for b in pos:
            pa, pb = (data["controllers"][n]["power_per_progress"][0] for n in (a, b))
            ca, cb = (_pooled(entries[n]["records"], "cost_of_transport") for n in (a, b))
            ta, tb = (_pooled(entries[n]["records"], "mean_abs_torque") for n in (a, b))
            eff = "supported" if pa < pb and ca < cb else ("mixed" if pa < pb or ca < cb else "not supported")
            if not all(math.isfinite(x) for x in (pa, pb, ca, cb)):
                eff = "undecided (a value is missing)"
            less = "supported" if ta < tb else "not supported"
            ev = _evidence(entries, a, b)
            eff_rows.append([a, b, _vs(pa, pb), _vs(ca, cb), ev, f"**{eff}**"])
            trq_rows.append([a, b, _vs(ta, tb), ev, f"**{less}**"])
            claims += [{"claim": "the learned policy is more power-efficient than the CPG", "learned": a, "cpg": b,
                        "power_per_progress": [pa, pb], "cost_of_transport": [ca, cb], "evidence": ev,
                        "verdict": eff},
                       {"claim": "the learned policy uses less torque than the CPG", "learned": a, "cpg": b,
                        "mean_abs_torque": [ta, tb], "evidence": ev, "verdict": less}]
    md = ["### *The learned policy is more power-efficient than the CPG*", "",
          "*supported* when the learned policy's mean power per unit of progress return and its cost of transport "
          "are both lower than the CPG's, *mixed* when one is. Each number is a mean over all of a controller's "
          "episodes (power per progress over those with progress return > 0), compared without a significance "
          "test.", "",
          *md_table(["learned policy", "CPG", "mech. power / progress return (W per unit), learned vs CPG",
                     "cost of transport, learned vs CPG", "evidence", "verdict"], eff_rows), "",
          *([f"{DASH} : no episode with progress return > 0 (power per progress), or none that moved forward "
             "(cost of transport).", ""] if any(DASH in " ".join(r) for r in eff_rows) else []),
          "### *The learned policy uses less torque than the CPG*", "",
          "*supported* when the learned policy's mean abs. torque, a mean over all of its episodes, is lower than "
          "the CPG's; no significance test.", "",
          *md_table(["learned policy", "CPG", "mean abs. torque (N·m), learned vs CPG", "evidence", "verdict"],
                    trq_rows), ""]
    return md, claims


def _tracking_claims(entries: dict[str, dict], data: dict, trq: list[str]):
    rows, claims = [], []
    for n in trq:
        if _variant(entries[n]) != "cvae":
            continue
        trk = data["controllers"][n]["tracking"]
        s, mono = trk["slope_vs_cycle"], trk["monotonic"]
        verdict = "supported" if s >= 0.5 and mono else "not supported"
        ev = _evidence(entries, n)
        rows.append([n, f"{s:.2f}" if math.isfinite(s) else DASH, {True: "yes", False: "no"}.get(mono, DASH), ev,
                     f"**{verdict}**"])
        claims.append({"claim": "the CVAE tracks omega", "learned": n, "slope_vs_cycle": s, "monotonic": mono,
                       "evidence": ev, "verdict": verdict})
    if not rows:
        return [], []
    return (["### *The CVAE tracks omega*", "",
             "*supported* when the slope of the observed gait freq. against the cycle freq. (least squares over the "
             "per-omega means; 1 = steps at its oscillator's frequency, 0 = one fixed gait) is at least 0.5 and the "
             "observed gait freq. rises with every step up in omega.", "",
             *md_table(["policy", "gait slope vs cycle freq.", "observed freq. rises with omega", "evidence",
                        "verdict"], rows), ""], claims)


def _claims(entries: dict[str, dict], data: dict) -> tuple[list[str], list[dict]]:
    pos = [n for n, e in entries.items() if e["control"] == "position"]
    trq = [n for n, e in entries.items() if e["control"] == "torque"]
    md, claims = ["## The thesis's claims against these numbers", ""], []
    if pos and trq:
        m, c = _efficiency_claims(entries, data, trq, pos)
        md, claims = md + m, claims + c
    m, c = _tracking_claims(entries, data, trq)
    md, claims = md + m, claims + c
    if not claims:
        md += ["(no claim applies to this set of controllers)", ""]
    return md, claims


# ---------------------------------------------------------------- figures

def _merged(budgets: Sequence[dict]) -> dict:
    return {"omegas": sorted({w for b in budgets for w in b["omegas"]}),
            "seeds": sorted({s for b in budgets for s in b["seeds"]}),
            "steps": sorted({s for b in budgets for s in b["steps"]}),
            "episodes": sum(b["episodes"] for b in budgets),
            "per_omega": sorted({k for b in budgets for k in b["per_omega"]})}


def _key_handles(b: dict) -> list:
    from matplotlib.lines import Line2D

    what = "95 % t-interval" if b["per_omega"] != [1] else "no interval (one episode)"
    return [Line2D([], [], color="0.35", marker="o", ms=4, label=f"mean; bars: {what} over {_seeds_text(b)}"),
            Line2D([], [], color="0.35", marker="o", ms=3, ls="", alpha=0.4, label=f"one episode ({_steps_text(b)})")]


def _points(ax, recs: Sequence[dict], ws: Sequence[float], xs: Sequence[float], key: str, color, nonneg: bool):
    """Per-episode dots and the per-omega mean with its 95 % t-interval (not drawn below 0 if ``nonneg``)."""
    mc = [mean_ci([r[key] for r in recs if r["omega"] == w]) for w in ws]
    m = np.array([a for a, _ in mc])
    h = np.nan_to_num(np.array([b for _, b in mc]))
    lo = np.minimum(h, np.maximum(m, 0.0)) if nonneg else h
    for w, x in zip(ws, xs):
        ys = [r[key] for r in recs if r["omega"] == w]
        ax.scatter([x] * len(ys), ys, s=12, color=color, alpha=0.45, lw=0)
    ax.errorbar(xs, m, yerr=[lo, h], fmt="o-", ms=4, lw=1.3, capsize=3, color=color)


def _legend(fig, handles, key=()) -> None:
    """The controllers' legend right of the axes, and under it the key to the marks."""
    fig.legend(handles=handles, title="controller", loc="upper left", bbox_to_anchor=(1.0, 0.92), fontsize=8,
               title_fontsize=8, alignment="left", frameon=False)
    if key:
        fig.legend(handles=list(key), loc="lower left", bbox_to_anchor=(1.0, 0.08), fontsize=8, frameon=False)


def _thousands(*axes) -> None:
    """Tick labels with thousands separators, as in the tables."""
    from matplotlib.ticker import FuncFormatter

    for axis in axes:
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}" if abs(v) >= 1000 else f"{v:g}"))


def _dodge(entries: dict[str, dict]) -> dict[str, float]:
    """A small sideways offset per controller, so that points at one omega do not hide each other."""
    ws = [r["omega"] for e in entries.values() for r in e["records"]]
    step = 0.012 * ((max(ws) - min(ws)) or 10.0)
    return {n: (i - (len(entries) - 1) / 2) * step for i, n in enumerate(entries)}


def _fig_vs_omega(entries, colors, key: str, ylabel: str, title: str, path: str, nonneg: bool, b: dict) -> None:
    from matplotlib.lines import Line2D

    fig, axes = plots.plt.subplots(1, 2, figsize=(11, 4.3), sharey=True)
    dodge, handles = _dodge(entries), []
    for n, e in entries.items():
        recs = e["records"]
        ws = sorted({r["omega"] for r in recs})
        cyc = [_cycle(recs, w) for w in ws]
        has = all(math.isfinite(c) for c in cyc)
        _points(axes[0], recs, ws, [w + dodge[n] for w in ws], key, colors[n], nonneg)
        if has:  # a measured frequency: drawn where it is, not set apart
            _points(axes[1], recs, ws, cyc, key, colors[n], nonneg)
        label = n if has else f"{n} (no oscillator:\nleft panel only)"
        handles.append(Line2D([], [], color=colors[n], marker="o", ms=4, label=label))
    axes[0].set_xlabel("commanded omega (rad/s)")
    axes[1].set_xlabel("cycle frequency of the controller's oscillator (rad/s)")
    axes[0].set_ylabel(ylabel)
    axes[1].tick_params(labelleft=True)
    for ax in axes:
        ax.grid(alpha=0.3)
        _thousands(ax.yaxis)
    fig.suptitle(title)
    fig.tight_layout()
    _legend(fig, handles, _key_handles(b))
    plots.save(fig, path, tight=True)


def _fig_gait_frequency(entries, colors, title: str, path: str, b: dict) -> None:
    from matplotlib.lines import Line2D

    fig, ax = plots.plt.subplots(figsize=(6.2, 4.6))
    handles, hi = [], 1.0
    for n, e in entries.items():
        recs = e["records"]
        ws = sorted({r["omega"] for r in recs})
        cyc = [_cycle(recs, w) for w in ws]
        hi = max(hi, *(r["observed_omega"] for r in recs), *(c for c in cyc if math.isfinite(c)))
        if all(math.isfinite(c) for c in cyc):
            _points(ax, recs, ws, cyc, "observed_omega", colors[n], True)
            handles.append(Line2D([], [], color=colors[n], marker="o", ms=4, label=n))
        else:
            ax.axhline(_pooled(recs, "observed_omega"), color=colors[n], ls="--", lw=1.2)
            label = f"{n} (no oscillator):\nmean over all omegas"
            handles.append(Line2D([], [], color=colors[n], ls="--", label=label))
    ax.plot([0, 1.05 * hi], [0, 1.05 * hi], color="k", ls=":", lw=1)
    key = [Line2D([], [], color="k", ls=":", lw=1, label="observed = cycle freq."), *_key_handles(b)]
    ax.set_xlim(0, 1.05 * hi)
    ax.set_ylim(0, 1.05 * hi)
    ax.set_xlabel("cycle frequency of the controller's oscillator (rad/s)")
    ax.set_ylabel("observed gait (stride) frequency (rad/s)")
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _legend(fig, handles, key)
    plots.save(fig, path, tight=True)


def _fig_power(entries, colors, title: str, path: str, b: dict) -> None:
    from matplotlib.lines import Line2D

    fig, ax = plots.plt.subplots(figsize=(6.2, 4.6))
    for n, e in entries.items():
        ax.scatter([r["progress_return"] for r in e["records"]], [r["mean_power"] for r in e["records"]],
                   color=colors[n], s=16, alpha=0.8, lw=0)
    ax.set_xlabel(f"progress return per episode ({_steps_text(b)})")
    ax.set_ylabel("mean mechanical power (W)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    _thousands(ax.xaxis, ax.yaxis)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _legend(fig, [Line2D([], [], color=colors[n], marker="o", ms=4, ls="", label=n) for n in entries])
    plots.save(fig, path, tight=True)


def limb_labels(env_id: str, names: Sequence[str]) -> list[str]:
    """Limb names for a gait diagram: on the Ant each foot with the leg it is on (its stock link names do not
    say where it is: ``front_right_foot`` is on the left hind leg, see :mod:`cpgbench.robots`); on the
    HalfCheetah its front and back foot spelled out."""
    from cpgbench.robots import ANT, ANT_LEG_POSITIONS, HALF_CHEETAH

    if env_id == ANT.env_id and tuple(names) == ANT.limb_names:
        return [f"{pos} leg ({n})" for pos, n in zip(ANT_LEG_POSITIONS, names)]
    if env_id == HALF_CHEETAH.env_id and tuple(names) == HALF_CHEETAH.limb_names:
        return [f"{'front' if n.startswith('f') else 'back'} foot ({n})" for n in names]
    return list(names)


def gait_file(name: str, omega: float) -> str:
    return f"gait_{safe_name(name)}_omega{float(omega):g}.png"


def _gait_figures(entries: dict[str, dict], colors: dict, out: str) -> tuple[list[str], list[str], list[str]]:
    """Gait diagrams at each controller's lowest and highest omega: (drawn now, kept from an earlier run,
    not available).  A diagram needs the episode's trace; the old index-named file it replaces is removed."""
    drawn, kept, absent = [], [], []
    for i, (n, e) in enumerate(entries.items()):
        ws = sorted({r["omega"] for r in e["records"]})
        for w in dict.fromkeys((ws[0], ws[-1])):
            fname = gait_file(n, w)
            rec = next((r for r in e["records"] if r["omega"] == w and "trace" in r), None)
            if rec is None:
                (kept if os.path.exists(os.path.join(out, fname)) else absent).append((n, fname))
                continue
            trace = {**rec["trace"], "limb_names": limb_labels(rec["env"], rec["trace"]["limb_names"])}
            cyc = fmt_num(rec["cycle_omega"])
            title = (f"{n}, commanded omega {w:g} rad/s, reset seed {rec['seed']}\ncycle freq. {cyc} rad/s, "
                     f"observed gait freq. {fmt_num(rec['observed_omega'])} rad/s")
            plots.gait_diagram(trace, os.path.join(out, fname), title, color=colors[n])
            drawn.append(fname)
            old = os.path.join(out, f"gait_{i}_omega{w:g}.png")
            if os.path.exists(old):
                os.remove(old)
    return drawn, kept, absent


def _figures(entries: dict[str, dict], out: str, b: dict, redrawn: Collection[str] = ()) -> dict:
    """All figures: (file, caption) pairs, the gait diagrams and their table, notes on what was not drawn and on
    the gait diagrams drawn from episodes run again (``redrawn``, :func:`redraw_gait_traces`)."""
    colors = plots.controller_colors(entries)
    per = f"{_seeds_text(b)} x {_steps_text(b)} per point"
    steps = f"progress return per episode of {_steps_text(b)}"
    _fig_vs_omega(entries, colors, "progress_return", steps, f"Progress return ({per})",
                  os.path.join(out, "progress_vs_omega.png"), False, b)
    _fig_vs_omega(entries, colors, "mean_abs_torque", "mean abs. torque (N·m)", f"Mean abs. torque ({per})",
                  os.path.join(out, "torque_vs_omega.png"), True, b)
    _fig_gait_frequency(entries, colors, f"Observed gait frequency vs cycle frequency\n({per})",
                        os.path.join(out, "gait_frequency.png"), b)
    grid = f"{len(b['omegas'])} omegas x {_seeds_text(b)} x {_steps_text(b)}"
    _fig_power(entries, colors, f"Mechanical power vs progress\none dot per episode: {grid} per controller",
               os.path.join(out, "power_vs_progress.png"), b)
    dodge = "on the left, different controllers' points at one omega are set slightly apart"
    figs = [("progress_vs_omega.png", f"Progress return against the commanded omega (left) and against each "
                                      f"controller's oscillator cycle frequency (right); {dodge}."),
            ("torque_vs_omega.png", f"Mean abs. torque against the commanded omega (left) and the cycle frequency "
                                    f"(right); {dodge}."),
            ("gait_frequency.png", "Observed gait frequency against the cycle frequency: on the dotted line a "
                                   "controller steps at its oscillator's frequency (so controllers that do lie on "
                                   "top of each other there)."),
            ("power_vs_progress.png", "Mean mechanical power against progress return, one dot per episode.")]
    drawn, kept, absent = _gait_figures(entries, colors, out)
    gaits = drawn + [f for _, f in kept]
    again = [f for f in gaits if f in set(redrawn)]
    kept = [(n, f) for n, f in kept if f not in again]
    notes = []
    if kept:
        notes.append(f"The {len(kept)} gait diagrams were drawn by the run that simulated these episodes; rebuilding "
                     "from the stored CSVs does not redraw them (the CSVs hold no per-step foot contacts).")
    if again:
        notes.append(f"The {len(again)} gait diagrams were drawn from their episodes run again (python "
                     "scripts/report.py --rebuild --redraw-gaits): the stored evaluation's reset seed, steps and env "
                     f"settings, each episode's progress return the stored CSV's to within {TRACE_RTOL:.0e} relative."
                     .replace("e-0", "e-"))
    if absent:
        who = ", ".join(dict.fromkeys(n for n, _ in absent))
        notes.append(f"No gait diagrams for {who}: they need the episodes' per-step foot contacts, which the "
                     "stored CSVs do not hold; a run of the report with its controllers draws them.")
    return {"figures": figs, "gaits": gaits, "gait_table": _gait_table(entries, set(gaits)), "notes": notes,
            "redrawn": again}


def _gait_table(entries: dict[str, dict], files: set[str]) -> list[str]:
    """The gait diagrams as a table: a row per controller, its lowest and highest commanded omega."""
    ends = {n: sorted({r["omega"] for r in e["records"]}) for n, e in entries.items()}
    ends = {n: (ws[0], ws[-1]) for n, ws in ends.items()}
    rows = [[n, *(f"![{n}, omega {w:g}]({gait_file(n, w)})" if gait_file(n, w) in files else DASH for w in ends[n])]
            for n in entries if any(gait_file(n, w) in files for w in ends[n])]
    if not rows:
        return []
    same = len(set(ends.values())) == 1
    lo, hi = next(iter(ends.values()))
    header = ["controller", f"commanded omega {lo:g} rad/s" if same else "lowest commanded omega",
              f"commanded omega {hi:g} rad/s" if same else "highest commanded omega"]
    return ["", "Gait diagrams: stance phases of each foot over the last 300 steps of the first reset seed's "
            "episode.", "", *md_table(header, rows)]


# ---------------------------------------------------------------- the report

def _head(entries: dict[str, dict], data: dict) -> list[str]:
    envs = sorted({str(r["env"]) for e in entries.values() for r in e["records"]})
    bs = [c["budget"] for c in data["controllers"].values()]
    if len({budget_text(b) for b in bs}) == 1:
        b = bs[0]
        grid = (f"the same grid: commanded omega = {fmt_omegas(b['omegas'])} rad/s x reset seeds "
                f"{fmt_omegas(b['seeds'])} x {_steps_text(b)} of {CONTROL_DT:g} s per episode "
                f"({b['episodes']} episodes per controller)")
    else:
        grid = "the grid under each controller's name"
    return ["# Side-by-side report: reward, torque and gait frequency", "",
            f"{len(entries)} controller{'s' if len(entries) != 1 else ''} on {', '.join(envs)}, each run through the "
            f"same evaluator on {grid}.", "", "How to read the numbers:", "", *TERMS, ""]


def library_versions() -> dict[str, str]:
    """The versions of the libraries an episode's numbers depend on (a learned policy's episode is reproducible
    on the same machine and library build, not bit for bit across them: docs/design.md#reproducibility)."""
    from importlib import metadata

    out = {}
    for lib in ("torch", "numpy", "pybullet", "gymnasium"):
        try:
            out[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            out[lib] = "not installed"
    return out


def _design_link(prov: dict) -> str:
    """docs/design.md's reproducibility section, linked relative to the folder the report was written to: the
    ``--out`` of its stored command when that is a path inside the repository it ran in (so that a rebuild
    elsewhere writes the same bytes), else named without a link."""
    words = str(prov.get("command", "")).split()
    out = words[words.index("--out") + 1] if "--out" in words[:-1] else ""
    rel = os.path.normpath(out) if out else ""
    if not rel or os.path.isabs(rel) or rel == ".." or rel.startswith(".." + os.sep):
        return "cpgbench's docs/design.md, Reproducibility"
    link = os.path.relpath(os.path.join("docs", "design.md"), rel).replace(os.sep, "/")
    return f"[docs/design.md]({link}#reproducibility)"


def _provenance_line(prov: dict | None) -> list[str]:
    if not isinstance(prov, dict) or not prov.get("command"):
        return []
    libs = ", ".join(f"{k} {v}" for k, v in sorted((prov.get("libraries") or {}).items()))
    where = ", ".join(x for x in (prov.get("machine"), f"Python {prov['python']}" if prov.get("python") else "",
                                  libs) if x)
    return [f"Simulated by `{prov['command']}` at commit {str(prov.get('git_commit', 'unknown'))[:7]} "
            f"({where}; {prov.get('date', 'date unknown')}). A learned policy's episode is reproducible on the same "
            "machine and library build; on another its numbers can differ (the simulation is chaotic, and "
            "floating-point sums differ between builds), a CPG's do not "
            f"({_design_link(prov)}).", ""]


def build_report(entries: dict[str, dict], out: str, redrawn: Collection[str] = (),
                 provenance: dict | None = None) -> dict:
    """``entries``: name -> {"describe": ..., "records": [...], "trained": [...], "control": ...}; writes
    ``out/report.md``, ``out/report.json`` and the figures, and returns what report.json holds.  ``redrawn``: the
    gait diagram files whose episodes a rebuild ran again (:func:`redraw_gait_traces`), drawn now or kept;
    report.json lists them as ``gaits_redrawn`` (absent when none), so that a later rebuild that keeps them says
    so too.  ``provenance``: the command, commit, machine and library versions that simulated the episodes
    (:func:`cpgbench.io.provenance` with ``libraries``), stored in report.json and named under the title; a
    rebuild keeps the stored one."""
    if not entries:
        raise CpgbenchError("the report needs at least one controller")
    for n, e in entries.items():
        if not e["records"]:
            raise CpgbenchError(f"{n}: no evaluation records")
    os.makedirs(out, exist_ok=True)
    data = {"controllers": {}}
    if provenance:
        data["provenance"] = provenance
    for name, e in entries.items():
        eff = [r["mean_power"] / r["progress_return"] for r in e["records"] if r["progress_return"] > 0]
        data["controllers"][name] = {
            "describe": e["describe"], "control": e["control"], "trained": [float(w) for w in e.get("trained", ())],
            "budget": budget(e["records"]), "table": _table(e["records"]),
            "tracking": tracking(e["records"], e.get("trained", ())), "power_per_progress": mean_ci(eff)}
    md = _head(entries, data) + _provenance_line(provenance) + _summary(entries, data)
    for name, e in entries.items():
        md += _section(name, e, data["controllers"][name])
    claims_md, data["claims"] = _claims(entries, data)
    b = _merged([c["budget"] for c in data["controllers"].values()])
    figs = _figures(entries, out, b, redrawn)
    data["figures"], data["figure_notes"] = [f for f, _ in figs["figures"]] + figs["gaits"], figs["notes"]
    if figs["redrawn"]:
        data["gaits_redrawn"] = figs["redrawn"]
    md += claims_md + ["## Figures", "", "One colour per controller, the same in every figure."]
    for f, caption in figs["figures"]:
        md += ["", caption, "", f"![{f}]({f})"]
    md += figs["gait_table"] + [x for note in figs["notes"] for x in ("", note)]
    atomic_write_text(os.path.join(out, "report.md"), "\n".join(md) + "\n")
    atomic_write_json(os.path.join(out, "report.json"), data)
    return data


def _stored_entry(out: str, path: str, name: str, c) -> dict:
    from cpgbench.evaluator import COLUMNS as EVAL_COLUMNS
    from cpgbench.evaluator import read_csv

    missing = [k for k in ("describe", "control", "trained") if not isinstance(c, dict) or k not in c]
    if missing:
        raise CpgbenchError(f"{path}: controller {name} has no {', '.join(missing)} (an older report.json): "
                            "run the report with its controllers instead")
    csv_path = os.path.join(out, f"eval_{name}.csv")
    if not os.path.isfile(csv_path):
        raise CpgbenchError(f"{csv_path} not found: a rebuild needs every controller's stored evaluation")
    recs = read_csv(csv_path)
    lacking = [k for k in EVAL_COLUMNS if recs and k not in recs[0]]
    if not recs or lacking:
        raise CpgbenchError(f"{csv_path} is not an evaluator CSV with records "
                            f"({'no rows' if not recs else 'no column ' + ', '.join(lacking[:3])})")
    flags = {w: row.get("flag", "") for w, row in (c.get("table") or {}).items()}
    for r in recs:
        r["flag"] = flags.get(str(float(r["omega"])), "")
    return {"describe": c["describe"], "records": recs, "trained": tuple(c["trained"]), "control": c["control"]}


def gait_episodes(entries: dict[str, dict]) -> list[tuple[str, dict]]:
    """The stored episodes the gait diagrams show, as (controller, record): per controller the first record (the
    first reset seed's episode) at its lowest and at its highest omega."""
    out = []
    for n, e in entries.items():
        ws = sorted({r["omega"] for r in e["records"]})
        out += [(n, next(r for r in e["records"] if r["omega"] == w)) for w in dict.fromkeys((ws[0], ws[-1]))]
    return out


def _env_overrides(ctrl, rec: dict) -> dict:
    """The env settings a stored episode ran with (its CSV row's position gain and torque scale) where they
    differ from the controller's own."""
    own = {"torque_scale": 1.0, **ctrl.env_kwargs()}
    out = {}
    for k in ("position_gain", "torque_scale"):
        v = rec.get(k)
        if isinstance(v, (int, float)) and math.isfinite(v) and v != own.get(k):
            out[k] = float(v)
    return out


def redraw_gait_traces(entries: dict[str, dict], load: Callable[[str, dict], object], out: str, executor=None,
                       progress=None) -> list[str]:
    """Run again, through the evaluator, the episodes the gait diagrams show (:func:`gait_episodes`: one per
    controller and its lowest and highest omega) with their stored reset seed, steps and env settings, keeping
    their traces, and put each trace on its stored record; returns the gait diagram files.

    ``load(name, entry)`` gives the controller ``entry`` was evaluated with.  Each episode must be the stored
    one: its progress return the stored CSV row's (``out/eval_<name>.csv``) to within :data:`TRACE_RTOL`
    relative, else a one-line :class:`CpgbenchError` naming the controller and omega."""
    from cpgbench.evaluator import EpisodeTask, run_episode
    from cpgbench.executor import SerialExecutor

    eps, ctrls = gait_episodes(entries), {}
    for n, rec in eps:
        if n not in ctrls:
            ctrls[n] = load(n, entries[n])
            ctrls[n].name = n
        if ctrls[n].env_id != rec["env"]:
            raise CpgbenchError(f"{n}: its controller file is for {ctrls[n].env_id}, its stored evaluation ran on "
                                f"{rec['env']}")
    tasks = [EpisodeTask(ctrls[n], rec["env"], float(rec["omega"]), int(rec["seed"]), int(rec["steps"]),
                         _env_overrides(ctrls[n], rec), keep_trace=True) for n, rec in eps]
    news = (executor or SerialExecutor()).map(run_episode, tasks, progress=progress)
    bad = [(n, rec, new) for (n, rec), new in zip(eps, news) if not math.isclose(
        float(new["progress_return"]), float(rec["progress_return"]), rel_tol=TRACE_RTOL, abs_tol=1e-9)]
    if bad:
        n, rec, new = bad[0]
        more = ", ".join(f"{m} at omega {r['omega']:g}" for m, r, _ in bad[1:])
        raise CpgbenchError(
            f"{n} at omega {rec['omega']:g}: the episode run again for its gait diagram (reset seed {rec['seed']}, "
            f"{rec['steps']} steps) has progress return {new['progress_return']:.9g}, its row in "
            f"{os.path.join(out, f'eval_{n}.csv')} {rec['progress_return']:.9g}: not the stored episode (its "
            "controller file, the code or this machine's floating point differ from the evaluation's?); nothing "
            f"redrawn{f' (also not the stored episode: {more})' if more else ''}")
    for (_, rec), new in zip(eps, news):
        rec["trace"] = new["trace"]
    return [gait_file(n, rec["omega"]) for n, rec in eps]


def _stored_redrawn(path: str, old: dict) -> list[str]:
    v = old.get("gaits_redrawn", [])
    if not isinstance(v, list) or not all(isinstance(f, str) for f in v):
        raise CpgbenchError(f"{path}: gaits_redrawn is not a list of file names")
    return v


def rebuild_report(out: str, load: Callable[[str, dict], object] | None = None, executor=None,
                   progress=None) -> dict:
    """Write ``out``'s report.md, report.json and figures again from its stored ``eval_<name>.csv`` files and
    ``report.json`` (descriptions, trained omegas, control, per-omega notes), without simulating.  The gait
    diagrams need per-step traces the CSVs do not hold: those already there are kept (``figure_notes`` says);
    with ``load`` (see :func:`redraw_gait_traces`, which runs on ``executor`` with ``progress``) their episodes
    are run again and checked against the CSVs, and the diagrams redrawn."""
    path = os.path.join(out, "report.json")
    old = read_json(path, "nothing to rebuild: {path} not found", "{path} is not a report.json ({exc})")
    ctrls = old.get("controllers") if isinstance(old, dict) else None
    if not isinstance(ctrls, dict) or not ctrls:
        raise CpgbenchError(f"{path} is not a report.json (no 'controllers')")
    entries = {n: _stored_entry(out, path, n, c) for n, c in ctrls.items()}
    redrawn = _stored_redrawn(path, old)
    if load is not None:
        redrawn = redraw_gait_traces(entries, load, out, executor, progress)
    return build_report(entries, out, redrawn, provenance=old.get("provenance"))
