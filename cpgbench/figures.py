"""The thesis's figures (Figs. 2.2, 2.3, 4.2, 4.3, 4.4, 4.5) redrawn from what the repository stores, and the
manifest that names, for each figure, its PNG files, a caption, the command and the zoo files it read.

Nothing here simulates: Figs. 2.2 / 2.3 integrate Eq. 2.1, Figs. 4.2 / 4.4 read each zoo entry's
``eval/eval.csv``, Fig. 4.5 each gain study's ``sensitivity.csv``, and Fig. 4.3 names the encoded-state figures
stored beside the learned entries (``scripts/figures.py --simulate-encoded`` draws them anew).  Every entry is
found by what its folder holds, so an entry added to the zoo appears on the next run.
"""

from __future__ import annotations

import glob
import json
import os
from collections.abc import Sequence

import numpy as np

from cpgbench import plots
from cpgbench.evaluator import read_csv
from cpgbench.io import repo_relative
from cpgbench.stats import mean_ci
from cpgbench.zoo import cpg_gait

FIGURE_IDS = ("Fig. 2.2", "Fig. 2.3", "Fig. 4.2", "Fig. 4.3", "Fig. 4.4", "Fig. 4.5")
NO_SIMULATION = ("Fig. 2.2", "Fig. 2.3", "Fig. 4.2", "Fig. 4.4", "Fig. 4.5")
FORMS = ("thesis", "angular")
ZOO = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "zoo")


def _json(path: str) -> dict:
    with open(path) as f:
        return json.load(f)


def _omegas_text(ws: Sequence[float]) -> str:
    return "{" + ", ".join(f"{w:g}" for w in ws) + "}"


def _learned_info(path: str) -> dict | None:
    cfg = _json(os.path.join(path, "config.json"))
    prov = os.path.join(path, "provenance.json")
    steps = _json(prov).get("timesteps", cfg.get("timesteps")) if os.path.exists(prov) else cfg.get("timesteps")
    budget = f"{steps / 1e6:.2g}M steps" if steps else "steps not stored"
    if cfg.get("variant") == "mlp":
        return {"kind": "plain PPO", "trained": [], "what": f"MLP PPO (no omega input), {budget}"}
    if cfg.get("omega_range"):
        lo, hi = cfg["omega_range"]
        kind, trained, p = "family", [float(lo), float(hi)], f"U({lo:g}, {hi:g})"
    else:
        trained = [float(w) for w in cfg.get("omegas", ())]
        kind, p = ("family" if len(trained) > 1 else "single omega"), _omegas_text(trained)
    if not trained:
        return None
    form = cfg.get("oscillator", "thesis")
    return {"kind": kind, "trained": trained, "what": f"{cfg['variant'].upper()} {p}, {form} form, {budget}"}


def entry_info(path: str) -> dict | None:
    """A zoo entry with an evaluation: name, robot, kind ("CPG", "family", "single omega", "plain PPO"), the
    omegas it was trained / optimized at, a one-line description and its eval records; None for other folders."""
    csv_path = os.path.join(path, "eval", "eval.csv")
    if not os.path.exists(csv_path):
        return None
    if os.path.exists(os.path.join(path, "cpg.json")):
        cfg = _json(os.path.join(path, "cpg.json"))
        opt = cfg.get("optimize", {})
        info = {"kind": "CPG", "trained": [float(w) for w in opt.get("omegas", ())],
                "what": (f"{cpg_gait(cfg)} CPG, {cfg.get('config', {}).get('form', 'thesis')} form, CMA-ES "
                         f"{opt.get('generations', '?')} gen x {opt.get('popsize', '?')}")}
        read = ["cpg.json"]
    elif os.path.exists(os.path.join(path, "config.json")):
        info = _learned_info(path)
        read = [f for f in ("config.json", "provenance.json") if os.path.exists(os.path.join(path, f))]
    else:
        return None
    recs = read_csv(csv_path)
    if info is None or not recs:
        return None
    return {**info, "name": os.path.basename(os.path.normpath(path)), "path": path, "env": str(recs[0]["env"]),
            "records": recs, "inputs": [csv_path, *(os.path.join(path, f) for f in read)]}


def zoo_entries(zoo: str = ZOO) -> list[dict]:
    """Every evaluated entry of the zoo, by name."""
    found = [entry_info(os.path.join(zoo, n)) for n in sorted(os.listdir(zoo))]
    return [e for e in found if e is not None]


def robots(entries: Sequence[dict]) -> list[str]:
    """The robots the entries run on: the thesis's two first, any other after them."""
    from cpgbench.zoo import ROBOTS

    envs = {e["env"] for e in entries}
    return [r for r in ROBOTS if r in envs] + sorted(envs - set(ROBOTS))


def reference_names(zoo: str = ZOO) -> list[str]:
    """The controllers of the zoo's side-by-side report (``report/report.json``), whose colours the figures keep."""
    path = os.path.join(zoo, "report", "report.json")
    return list(_json(path).get("controllers", {})) if os.path.exists(path) else []


def entry_colors(names: Sequence[str], reference: Sequence[str] = ()) -> dict[str, str]:
    """One colour per name: a name of ``reference`` (the report's controllers) keeps the colour
    :func:`cpgbench.plots.controller_colors` gives it there; the other names, in sorted order, take the colours
    the reference leaves free (tab10's, then tab20's light ones)."""
    ref = plots.controller_colors(reference) if reference else {}
    tab10 = [plots.matplotlib.colors.to_hex(c) for c in plots.plt.get_cmap("tab10").colors]
    light = [plots.matplotlib.colors.to_hex(c) for c in plots.plt.get_cmap("tab20").colors[1::2]]
    free = [c for c in tab10 + light if c not in set(ref.values())]
    rest = sorted(set(names) - set(ref))
    return {**{n: ref[n] for n in names if n in ref}, **{n: free[i % len(free)] for i, n in enumerate(rest)}}


def per_omega(recs: Sequence[dict], key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commanded omegas, the mean of ``key`` at each and the half-width of its 95 % t-interval."""
    ws = sorted({float(r["omega"]) for r in recs})
    mc = [mean_ci([float(r[key]) for r in recs if float(r["omega"]) == w]) for w in ws]
    return np.array(ws), np.array([m for m, _ in mc]), np.nan_to_num(np.array([h for _, h in mc]))


def budget(entries: Sequence[dict]) -> str:
    """The evaluation budget behind each point: reset seeds x control steps per commanded omega."""
    seeds, steps, omegas = set(), set(), set()
    for e in entries:
        ws = {float(r["omega"]) for r in e["records"]}
        omegas |= ws
        seeds |= {sum(float(r["omega"]) == w for r in e["records"]) for w in ws}
        steps |= {int(r["steps"]) for r in e["records"]}

    def span(xs):
        return f"{min(xs):g}" if len(xs) == 1 else f"{min(xs):g}-{max(xs):g}"

    return (f"n = {span(seeds)} reset seeds x {span(steps)} control steps per point, "
            f"{len(omegas)} commanded omegas {min(omegas):g}-{max(omegas):g} rad/s")


def _key(fig, handles, loc="upper left", anchor=(1.01, 1.0), transform=None):
    """A legend right of the axes (a figure legend, so that the saved figure's tight crop keeps it)."""
    fig.legend(handles=handles, loc=loc, bbox_to_anchor=anchor, bbox_transform=transform or fig.transFigure,
               fontsize=7.5, frameon=False)


def _label(e: dict) -> str:
    """An entry's legend line: name, what it is, and how many of its episodes ended in a fall."""
    falls = sum(bool(r.get("fell")) for r in e["records"])
    return f"{e['name']}: {e['what']}" + (f" (fell in {falls} of {len(e['records'])} episodes)" if falls else "")


MARKERS = "osD^vPX<>hp8"  # with the colour, one marker per entry of a figure


def _key_lines(cycle: str) -> list:
    from matplotlib.lines import Line2D

    return [Line2D([], [], color="k", ls="--", lw=1, label="identity: observed = commanded omega"),
            Line2D([], [], color="0.4", ls=":", lw=1.3, label=cycle),
            Line2D([], [], color="0.4", marker="o", ms=4, label="observed: mean, bars 95 % t-interval")]


def _frame(ax, omegas: Sequence[float], top: float, xlabel: str) -> None:
    """The commanded omegas' range on x (with a margin), 0 to ``top`` on y, the identity line dashed."""
    lo, hi = min(omegas), max(omegas)
    pad = 0.06 * ((hi - lo) or hi)
    ax.plot([0, 2 * max(hi, top)], [0, 2 * max(hi, top)], "k--", lw=1)
    ax.set_xlim(lo - pad, hi + pad)
    ax.set_ylim(0, 1.05 * top)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("observed gait (stride) angular frequency (rad/s)")
    ax.grid(alpha=0.3)


def frequency_figure(entries: Sequence[dict], colors: dict, path: str, title: str) -> None:
    """Fig. 4.2: observed gait frequency (mean, 95 % t-interval over the reset seeds) against the commanded omega,
    one colour and marker per entry, its oscillator's cycle frequency dotted, the identity dashed; legend right
    of the axes."""
    from matplotlib.lines import Line2D

    fig, ax = plots.plt.subplots(figsize=(7.5, 5.2))
    step = 0.06 if len(entries) > 1 else 0.0  # set apart slightly so that the intervals do not hide each other
    handles, top, omegas = [], 1.0, set()
    for i, e in enumerate(entries):
        c, mk, recs = colors[e["name"]], MARKERS[i % len(MARKERS)], e["records"]
        ws, m, h = per_omega(recs, "observed_omega")
        ax.errorbar(ws + (i - (len(entries) - 1) / 2) * step, m, yerr=h, fmt=f"{mk}-", ms=3.5, lw=1.2,
                    capsize=2.5, color=c)
        _, cyc, _ = per_omega(recs, "cycle_omega")
        if np.isfinite(cyc).all():
            ax.plot(ws, cyc, ":", lw=1.3, color=c)
        top = max(top, np.nanmax(m + h), np.nanmax(np.where(np.isfinite(cyc), cyc, 0)), ws.max())
        omegas |= set(ws)
        handles.append(Line2D([], [], color=c, marker=mk, ms=4, label=_label(e)))
    _frame(ax, sorted(omegas), top, "commanded omega (rad/s)")
    ax.set_title(title, fontsize=9)
    fig.legend(handles=handles, title="entry (colour, marker)", loc="upper left", bbox_to_anchor=(1.01, 1.0),
               bbox_transform=ax.transAxes, fontsize=7.5, title_fontsize=8, frameon=False, alignment="left")
    _key(fig, _key_lines("the entry's oscillator cycle frequency"), loc="lower left", anchor=(1.01, 0.0),
         transform=ax.transAxes)
    plots.save(fig, path, tight=True)


def single_omega_figure(entries: Sequence[dict], colors: dict, path: str, title: str) -> None:
    """Fig. 4.4: policies trained at one omega each.  Left: the observed gait frequency at the omega it was
    trained for; right: the same policy commanded every evaluated omega (its trained omega starred)."""
    from matplotlib.lines import Line2D

    fig, (ax0, ax1) = plots.plt.subplots(1, 2, figsize=(11, 4.6))
    handles, top, own, omegas = [], 1.0, [], set()
    for i, e in enumerate(entries):
        c, mk, w0 = colors[e["name"]], MARKERS[i % len(MARKERS)], e["trained"][0]
        ws, m, h = per_omega(e["records"], "observed_omega")
        _, cyc, _ = per_omega(e["records"], "cycle_omega")
        k = int(np.argmin(np.abs(ws - w0)))
        ax0.errorbar([ws[k]], [m[k]], yerr=[h[k]], fmt=mk, ms=7, capsize=3, color=c)
        own.append((ws[k], cyc[k]))
        ax1.errorbar(ws, m, yerr=h, fmt=f"{mk}-", ms=3.5, lw=1, capsize=2, color=c)
        ax1.plot([ws[k]], [m[k]], "*", ms=15, color=c, mec="k", mew=0.7)
        ax1.plot(ws, cyc, ":", lw=1.2, color=c)
        top = max(top, np.nanmax(m + h), np.nanmax(cyc), ws.max())
        omegas |= set(ws)
        handles.append(Line2D([], [], color=c, marker=mk, ms=5, label=_label(e)))
    own.sort()
    ax0.plot([p for p, _ in own], [q for _, q in own], ":", color="0.4", lw=1.3)
    _frame(ax0, [p for p, _ in own], top, "omega the policy was trained for = commanded omega (rad/s)")
    _frame(ax1, sorted(omegas), top, "commanded omega (rad/s)")
    ax0.set_title("each policy at its own omega", fontsize=9)
    ax1.set_title("each policy at every commanded omega (star: its own)", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _key(fig, handles + _key_lines("oscillator cycle frequency"), anchor=(1.0, 0.9))
    plots.save(fig, path, tight=True)


def vector_field_grid(path: str, form: str = "thesis", omegas=(10.0, 25.0), alphas=(0.4, 1.0)) -> None:
    """Fig. 2.3 as the thesis draws it: the Eq. 2.1 field for each (omega, alpha), arrows on one common scale
    (omega sets the tangential component, alpha the radial one)."""
    from cpgbench.oscillator import R0, vector_field

    g = np.linspace(-4, 4, 17)
    X, Y = np.meshgrid(g, g)
    S = np.stack([X.ravel(), Y.ravel()], -1)
    fields = {(w, a): vector_field(S, w, alpha=a, form=form) for a in alphas for w in omegas}
    scale = max(np.hypot(V[:, 0], V[:, 1]).max() for V in fields.values()) * 9
    fig, axes = plots.plt.subplots(len(alphas), len(omegas), figsize=(4.2 * len(omegas), 4.2 * len(alphas)),
                                   squeeze=False)
    t = np.linspace(0, 2 * np.pi, 200)
    for (w, a), V in fields.items():
        ax = axes[alphas.index(a)][omegas.index(w)]
        ax.quiver(X, Y, V[:, 0].reshape(X.shape), V[:, 1].reshape(X.shape), color="0.35", scale=scale,
                  scale_units="width", width=0.004)
        ax.plot(R0 * np.cos(t), R0 * np.sin(t), "k:", lw=1.5)
        ax.set_aspect("equal")
        ax.set_title(f"omega = {w:g} rad/s, alpha = {a:g} (1/s)", fontsize=9)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    fig.suptitle(f"Eq. 2.1 ({form} form): the field for each omega and alpha, arrows on one scale; "
                 f"dotted: the limit cycle r0 = {R0:g}", fontsize=9)
    fig.tight_layout()
    plots.save(fig, path)


# ---------------------------------------------------------------- one function per thesis figure
# each returns its manifest entry: {"files": [...], "caption": ..., "inputs": [...]} (+ "note" / "missing")

def vector_field_entries(out: str) -> dict[str, dict]:
    """Figs. 2.2 and 2.3, each for Eq. 2.1 as printed (thesis form) and in the angular form the zoo runs."""
    f22, f23 = [], []
    for form in FORMS:
        a, b = plots.vector_field_figures(out, form, names=(f"fig2_2_vector_field_{form}.png",
                                                            f"fig2_3_omega_alpha_{form}.png"))
        f22.append(a)
        f23 += [os.path.join(out, f"fig2_3_field_grid_{form}.png"), b]
        vector_field_grid(f23[-2], form)
    forms = "one PNG per form of Eq. 2.1: thesis (as printed, turns at omega / r0) and angular (turns at omega)"
    return {
        "Fig. 2.2": {"files": f22, "inputs": [], "caption": (
            "Eq. 2.1 vector field in the oscillator plane (x, y, dimensionless) at omega = 10 rad/s, alpha = "
            "omega / 25, with four Euler-integrated trajectories (dt 2 ms, 6 s) converging to the limit cycle "
            f"r0 = 2.4 (dotted); {forms}; computed from Eq. 2.1, no stored input")},
        "Fig. 2.3": {"files": f23, "inputs": [], "caption": (
            "Effect of omega and alpha on Eq. 2.1: field_grid, the field at omega 10 / 25 rad/s x alpha 0.4 / 1.0 "
            "1/s with arrows on one scale (omega sets the tangential, alpha the radial component); omega_alpha, "
            "x(t) for omega 10 / 15 / 25 rad/s and r(t) for alpha 0.1 / 0.4 / 1.6 over 2 s (Euler, dt 1 ms); "
            f"{forms}; computed, no stored input")},
    }


def _colors(entries: Sequence[dict], zoo: str) -> dict[str, str]:
    """One colour per entry of a figure, the report's controllers in their colours there (:func:`entry_colors`)."""
    return entry_colors([e["name"] for e in entries], reference_names(zoo))


def _inputs(entries: Sequence[dict], zoo: str) -> list[str]:
    report = os.path.join(zoo, "report", "report.json")
    return [p for e in entries for p in e["inputs"]] + ([report] if os.path.exists(report) else [])


def frequency_entry(entries: Sequence[dict], zoo: str, out: str) -> dict:
    """Fig. 4.2: one PNG per robot, every entry that is not a single-omega run."""
    files, counts = [], []
    fams = [e for e in entries if e["kind"] != "single omega"]
    for robot in robots(fams):
        es = [e for e in fams if e["env"] == robot]
        files.append(os.path.join(out, f"fig4_2_{robot}.png"))
        counts.append(f"{robot} {len(es)}")
        title = f"Fig. 4.2, {robot}: observed gait frequency vs commanded omega, {len(es)} zoo entries\n{budget(es)}"
        frequency_figure(es, _colors(es, zoo), files[-1], title)
    if not files:
        return {"files": [], "inputs": [], "missing": "no zoo entry with an eval/eval.csv"}
    return {"files": files, "inputs": _inputs(fams, zoo), "caption": (
        "One PNG per robot, every CPG, learned-family and plain-PPO zoo entry with an eval.csv (entries: "
        f"{', '.join(counts)}): observed gait (stride) angular frequency (rad/s) against the commanded omega "
        f"(rad/s), mean with its 95 % t-interval over {budget(fams)}; dotted: each entry's oscillator cycle "
        "frequency; dashed: identity")}


def single_omega_entry(entries: Sequence[dict], zoo: str, out: str) -> dict:
    """Fig. 4.4: the policies trained at one omega each, one PNG per robot that has them."""
    files = []
    singles = [e for e in entries if e["kind"] == "single omega"]
    if not singles:
        return {"files": [], "inputs": [], "missing": "no zoo entry trained at a single omega (config.json omegas "
                                                      "with one value) has an eval/eval.csv"}
    for robot in robots(singles):
        es = sorted((e for e in singles if e["env"] == robot), key=lambda e: e["trained"][0])
        files.append(os.path.join(out, f"fig4_4_{robot}.png"))
        title = f"Fig. 4.4, {robot}: {len(es)} policies trained at one omega each\n{budget(es)}"
        single_omega_figure(es, _colors(es, zoo), files[-1], title)
    what = "; ".join(f"{e['name']}: {e['what']}" for e in singles)
    entry = {"files": files, "inputs": _inputs(singles, zoo), "caption": (
        "Policies trained at a single omega: observed gait (stride) angular frequency (rad/s) at the omega each "
        "was trained for (left) and at every commanded omega (right; star: its own), mean with its 95 % "
        f"t-interval over {budget(singles)}; dotted: cycle frequency; dashed: identity ({what})")}
    absent = [r for r in robots(entries) if r not in robots(singles)]
    if absent:
        entry["note"] = f"no single-omega entry stored for {', '.join(absent)}"
    return entry


def sensitivity_studies(zoo: str = ZOO) -> list[str]:
    """Every gain study the zoo stores: ``zoo/gain-study*/`` (one per robot), ``zoo/sensitivity/`` and
    ``zoo/<entry>/sensitivity/``."""
    found = sorted(glob.glob(os.path.join(zoo, "gain-study*", "sensitivity.csv")))
    found += glob.glob(os.path.join(zoo, "sensitivity", "sensitivity.csv"))
    return found + sorted(glob.glob(os.path.join(zoo, "*", "sensitivity", "sensitivity.csv")))


def gain_label(name: str, kind: str, base: float) -> str:
    """The x-axis of a controller's row in Fig. 4.5: which gain is scaled, as a multiple of what (two lines)."""
    if kind == "position_gain":
        return (f"{name}: CPG position gain (PD stiffness of POSITION_CONTROL)\n"
                f"as a multiple of the {base:g} it was optimized with (log scale)")
    return (f"{name}: learned policy's torque scale (multiplier on its torques)\n"
            f"as a multiple of the {base:g} it was trained with (log scale)")


def study_names(folder: str) -> dict[str, str]:
    """A stored gain study's learned controllers under their entry's name: its summary.json names the checkpoint
    each was swept from (``zoo/hc-cvae-default/checkpoint.pt`` -> ``hc-cvae-default``), where studies made before
    ``gain_sensitivity.py`` named a policy by its folder stored the variant alone (``cvae``)."""
    path = os.path.join(folder, "summary.json")
    if not os.path.exists(path):
        return {}
    with open(path) as f:
        ctrls = json.load(f).get("controllers", {})
    names = {}
    for name, c in ctrls.items():
        file = str(c.get("describe", {}).get("file", ""))
        if file.endswith(".pt"):
            names[name] = os.path.basename(os.path.dirname(file)) or name
    return names


def sensitivity_figure(csv_path: str, path: str, title: str,
                       names: dict[str, str] | None = None) -> tuple[str, list[str]]:
    """Redraw one gain study from its sensitivity.csv (Fig. 4.5), each controller under ``names``' name for it
    (default: the one the CSV stores); returns its budget as text and the controllers' names, sorted."""
    recs = read_csv(csv_path)
    names = names or {}
    groups: dict[str, list[dict]] = {}
    for r in recs:
        groups.setdefault(names.get(str(r["controller"]), str(r["controller"])), []).append(r)
    labels = {}
    for n, rs in groups.items():
        kind = str(rs[0]["gain_kind"])
        at_one = [float(r[kind]) for r in rs if abs(float(r["gain_scale"]) - 1.0) < 1e-9]
        labels[n] = gain_label(n, kind, at_one[0] if at_one else float("nan"))
    scales = sorted({round(float(r["gain_scale"]), 6) for r in recs})
    cells: dict[tuple, int] = {}
    for r in recs:
        k = (r["controller"], r["omega"], round(float(r["gain_scale"]), 6))
        cells[k] = cells.get(k, 0) + 1
    n, steps = sorted(set(cells.values())), sorted({int(r["steps"]) for r in recs})
    omegas = sorted({float(r["omega"]) for r in recs})
    b = (f"n = {'-'.join(map(str, n))} reset seeds x {'-'.join(map(str, steps))} control steps per point, "
         f"{len(scales)} scales {scales[0]:g}x-{scales[-1]:g}x, omega {_omegas_text(omegas)} rad/s")
    plots.sensitivity_plot(groups, path, title=f"{title}\n{b}", xlabels=labels)
    return b, sorted(groups)


def sensitivity_entry(zoo: str, out: str) -> dict:
    """Fig. 4.5: every stored gain study, one PNG each."""
    files, inputs, parts = [], [], []
    for csv_path in sensitivity_studies(zoo):
        folder = os.path.dirname(csv_path)
        tag = os.path.relpath(folder, zoo).replace(os.sep, "-").removesuffix("-sensitivity")
        tag = "zoo-sensitivity" if tag == "sensitivity" else tag
        files.append(os.path.join(out, f"fig4_5_{tag}.png"))
        b, ctrls = sensitivity_figure(csv_path, files[-1], f"Fig. 4.5, {repo_relative(folder)}: relative "
                                      "cumulative progress vs the actuator gain", names=study_names(folder))
        parts.append(f"{repo_relative(folder)} ({', '.join(ctrls)}; {b})")
        inputs += [csv_path] + [p for p in (os.path.join(folder, "summary.json"),) if os.path.exists(p)]
    if not files:
        return {"files": [], "inputs": [], "missing": "no gain study (sensitivity/sensitivity.csv) in the zoo"}
    return {"files": files, "inputs": inputs, "caption": (
        "Gain sensitivity, one PNG per stored study and one row per controller: relative cumulative progress "
        "(progress / its mean at scale 1, same omega; band: 95 % t-interval) and mean |torque| (N·m) against the "
        "gain scale (log x: CPG position gain or learned torque scale, as a multiple of its own value), one line "
        f"per omega: {'; '.join(parts)}")}


def encoded_file(zoo: str, name: str, omega: float, ext: str = "png") -> str:
    """Where ``scripts/plot_encoded_states.py`` stored an entry's encoded-state figure at ``omega``."""
    return os.path.join(zoo, name, "encoded", f"encoded_states_omega{float(omega):g}.{ext}")


def default_encoded_entries(entries: Sequence[dict], zoo: str, omegas: Sequence[float]) -> list[str]:
    """The Ant CVAE family with the highest worst-case progress (min over omegas of the mean over reset seeds)
    among those with encoded-state figures stored at ``omegas``."""
    ok = [e for e in entries if e["kind"] == "family" and e["env"] == "AntBulletEnv-v0" and
          e["what"].startswith("CVAE") and all(os.path.exists(encoded_file(zoo, e["name"], w)) for w in omegas)]
    return [max(ok, key=lambda e: per_omega(e["records"], "progress_return")[1].min())["name"]] if ok else []


def _made_by(zoo: str, name: str) -> str | None:
    """The entry README's plot_encoded_states.py command line, if it names one."""
    readme = os.path.join(zoo, name, "README.md")
    if not os.path.exists(readme):
        return None
    with open(readme) as f:
        return next((ln.strip() for ln in f if "plot_encoded_states.py" in ln and ln.startswith("    ")), None)


def encoded_caption(names: Sequence[str], omegas: Sequence[float], steps: Sequence[int]) -> str:
    return (f"Encoded state of {', '.join(names)} over one episode (reset seed 0, {'/'.join(map(str, steps))} "
            f"control steps of 0.0165 s) at commanded omega {_omegas_text(omegas)} rad/s: one panel per (x, y) "
            "pair of the encoded state (dimensionless), dotted the limit cycle r0 = 2.4; panel titles: mean "
            "|r - r0| / r0 and angular velocity w (rad/s); one PNG per entry and omega")


def stored_encoded_entry(entries: Sequence[dict], zoo: str, names: Sequence[str] | None = None,
                         omegas: Sequence[float] = (10.0, 25.0)) -> dict:
    """Fig. 4.3 from the encoded-state figures stored beside the entries (nothing is drawn)."""
    names = list(names) if names else default_encoded_entries(entries, zoo, omegas)
    files, inputs, steps, made = [], [], set(), []
    for n in names:
        for w in omegas:
            png, js = encoded_file(zoo, n, w), encoded_file(zoo, n, w, "json")
            if os.path.exists(png) and os.path.exists(js):
                files.append(png)
                inputs += [png, js]
                steps.add(int(_json(js).get("steps", 0)))
        made.append(_made_by(zoo, n))
    if not files:
        return {"files": [], "inputs": [], "missing": (
            f"no stored encoded-state figure (zoo/<entry>/encoded/encoded_states_omega<W>.png) for "
            f"{', '.join(names) or 'any Ant CVAE family'} at omega {_omegas_text(omegas)}; "
            "scripts/figures.py --simulate-encoded draws them")}
    return {"files": files, "inputs": inputs, "caption": encoded_caption(names, omegas, sorted(steps)),
            "note": "the files are the entries' stored figures, reused as they are", "made_by": [m for m in made if m]}


def build(zoo: str, out: str, ids: Sequence[str] = FIGURE_IDS, encoded: dict | None = None) -> dict[str, dict]:
    """Draw the figures ``ids`` into ``out``; their manifest entries, paths relative to the repository.
    ``encoded`` (a Fig. 4.3 entry drawn elsewhere) replaces the stored encoded-state figures."""
    os.makedirs(out, exist_ok=True)
    entries = zoo_entries(zoo)
    made: dict[str, dict] = {}
    if {"Fig. 2.2", "Fig. 2.3"} & set(ids):
        made.update(vector_field_entries(out))
    if "Fig. 4.2" in ids:
        made["Fig. 4.2"] = frequency_entry(entries, zoo, out)
    if "Fig. 4.3" in ids:
        made["Fig. 4.3"] = encoded if encoded is not None else stored_encoded_entry(entries, zoo)
    if "Fig. 4.4" in ids:
        made["Fig. 4.4"] = single_omega_entry(entries, zoo, out)
    if "Fig. 4.5" in ids:
        made["Fig. 4.5"] = sensitivity_entry(zoo, out)
    for e in made.values():
        e["files"] = [repo_relative(p) for p in e["files"]]
        e["inputs"] = [repo_relative(p) for p in dict.fromkeys(e["inputs"])]
    return {k: made[k] for k in FIGURE_IDS if k in made}


def write_manifest(out: str, made: dict[str, dict], command: str) -> str:
    """``out/figures.json``: the entries of an earlier run kept for the figures not drawn now, each with
    ``command``; its path."""
    from cpgbench.io import atomic_write_json

    path = os.path.join(out, "figures.json")
    old = _json(path) if os.path.exists(path) else {}
    new = {k: {"files": e["files"], "caption": e.get("caption", ""), "command": command, **{
        f: e[f] for f in ("inputs", "missing", "note", "made_by") if f in e}} for k, e in made.items()}
    merged = {**{k: v for k, v in old.items() if k in FIGURE_IDS}, **new}
    atomic_write_json(path, {k: merged[k] for k in FIGURE_IDS if k in merged})
    return path
