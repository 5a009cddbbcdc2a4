"""The project's figures (matplotlib, Agg backend), all written atomically as PNG."""

from __future__ import annotations

import os
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cpgbench.oscillator import R0, vector_field  # noqa: E402


def save(fig, path: str, dpi: int = 110, tight: bool = False) -> None:
    """Write ``fig`` as PNG atomically and close it; ``tight``: crop to what is drawn, a legend outside the
    axes included."""
    tmp = f"{path}.tmp.png"
    fig.savefig(tmp, dpi=dpi, **({"bbox_inches": "tight", "pad_inches": 0.1} if tight else {}))
    plt.close(fig)
    os.replace(tmp, path)


def controller_colors(names) -> dict[str, str]:
    """One colour per controller, the same in every figure of a report: the sorted names take tab10's colours
    in order (tab20's past 10 names)."""
    names = sorted(set(names))
    cmap = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    return {n: matplotlib.colors.to_hex(cmap(i % cmap.N)) for i, n in enumerate(names)}


def _group(records: Sequence[dict], key: str, by: str = "omega") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xs = sorted({r[by] for r in records})
    vals = [[r[key] for r in records if r[by] == x] for x in xs]
    return np.array(xs), np.array([np.mean(v) for v in vals]), np.array([np.std(v) for v in vals])


def frequency_plot(records: Sequence[dict], path: str, title: str, trained: Sequence[float] = ()) -> None:
    """Observed gait angular frequency vs commanded omega, with identity and cycle_omega lines (Fig. 4.2/4.4)."""
    w, obs, sd = _group(records, "observed_omega")
    _, cyc, _ = _group(records, "cycle_omega")
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    ax.plot(w, w, "k--", lw=1, label="identity (observed = omega)")
    ax.plot(w, cyc, "C1:", lw=1.5, label="oscillator cycle_omega")
    ax.errorbar(w, obs, yerr=sd, fmt="o-", color="C0", capsize=3, label="observed (mean ± sd over seeds)")
    for t in trained:
        ax.axvline(t, color="0.85", lw=6, zorder=0)
    if trained:
        ax.plot([], [], color="0.85", lw=6, label="trained omega")
    ax.set_xlabel("commanded omega (rad/s)")
    ax.set_ylabel("observed gait angular frequency (rad/s)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, path)


def gait_diagram(trace: dict, path: str, title: str, window: int = 300, color: str | None = None) -> None:
    """Footfall diagram: limbs on the y axis, time on the x axis, stance as bars (in ``color``, else one colour
    per limb)."""
    c = np.asarray(trace["contacts"])[-window:]
    dt = trace["dt"]
    fig, ax = plt.subplots(figsize=(8, 0.5 + 0.45 * c.shape[1]))
    for k in range(c.shape[1]):
        col = c[:, k]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], col, [0]])))
        bars = [(s * dt, (e - s) * dt) for s, e in zip(edges[0::2], edges[1::2])]
        ax.broken_barh(bars, (k - 0.4, 0.8), color=color or f"C{k}")
    ax.set_yticks(range(c.shape[1]))
    ax.set_yticklabels(trace["limb_names"])
    ax.set_xlabel(f"time (s), last {len(c)} steps")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    save(fig, path)


def vector_field_figures(out: str, form: str = "thesis",
                         names: Sequence[str] = ("vector_field.png", "omega_alpha.png")) -> list[str]:
    """Fig. 2.2 (field + trajectories to the limit cycle) and Fig. 2.3 (effect of omega and alpha), written as
    ``out/names[0]`` and ``out/names[1]``."""
    from cpgbench.oscillator import integrate

    paths = []
    g = np.linspace(-4, 4, 21)
    X, Y = np.meshgrid(g, g)
    S = np.stack([X.ravel(), Y.ravel()], -1)
    V = vector_field(S, 10.0, form=form)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.quiver(X, Y, V[:, 0].reshape(X.shape), V[:, 1].reshape(X.shape), color="0.6")
    for s0 in ([0.2, 0.0], [3.8, 3.8], [-3.5, 0.5], [0.0, -0.8]):
        tr = integrate(np.array(s0), 10.0, 0.002, 3000, form=form)
        ax.plot(tr[:, 0], tr[:, 1], lw=1.2)
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(R0 * np.cos(t), R0 * np.sin(t), "k:", lw=2, label=f"limit cycle r0={R0}")
    ax.set_aspect("equal")
    ax.set_title(f"Eq. 2.1 ({form} form), omega=10, alpha=omega/25")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, names[0]))
    save(fig, paths[-1])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    dt = 0.001
    for w in (10.0, 15.0, 25.0):
        tr = integrate(np.array([0.3, 0.0]), w, dt, 2000, form=form)
        axes[0].plot(np.arange(len(tr)) * dt, tr[:, 0], label=f"omega={w:g}")
    for a in (0.1, 0.4, 1.6):
        tr = integrate(np.array([0.3, 0.0]), 10.0, dt, 2000, alpha=a, form=form)
        axes[1].plot(np.arange(len(tr)) * dt, np.hypot(tr[:, 0], tr[:, 1]), label=f"alpha={a:g}")
    axes[0].set_title(f"x(t), Eq. 2.1 ({form} form): omega sets the frequency", fontsize=10)
    axes[1].set_title("r(t), omega = 10: alpha sets the convergence rate", fontsize=10)
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, names[1]))
    save(fig, paths[-1])
    return paths


def _group_ci(records: Sequence[dict], key: str, by: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per value of ``by``: the mean of ``key`` and the half-width of its 95 % t-interval."""
    from cpgbench.stats import mean_ci

    xs = sorted({r[by] for r in records})
    mc = [mean_ci([r[key] for r in records if r[by] == x]) for x in xs]
    return np.array(xs), np.array([m for m, _ in mc]), np.nan_to_num(np.array([h for _, h in mc]))


def sensitivity_plot(groups: dict[str, list[dict]], path: str, title: str | None = None,
                     xlabels: dict[str, str] | None = None) -> None:
    """Relative progress vs gain scale (log x), one line per (controller, omega), its 95 % t-interval over the
    reset seeds as a band; mean |torque| beside.  With ``xlabels`` (controller -> what its gain scale is) one row
    per controller, each with its own x-axis label; without, all on one pair of axes (solid: the first)."""
    rows = list(groups) if xlabels else [None]
    fig, axes = plt.subplots(len(rows), 2, figsize=(11, 0.4 + 3.9 * len(rows)), squeeze=False)
    for ci, (label, recs) in enumerate(groups.items()):
        ax0, ax1 = axes[rows.index(label) if xlabels else 0]
        recs = [{**r, "gain_scale": round(float(r["gain_scale"]), 6)} for r in recs]  # 0.464159 == 0.46415900000000004
        ls = "-" if ci == 0 or xlabels else "--"
        for wi, w in enumerate(sorted({r["omega"] for r in recs})):
            rw = [r for r in recs if r["omega"] == w]
            s, m, h = _group_ci(rw, "relative_progress", "gain_scale")
            ax0.plot(s, m, ls, marker="o", ms=3, color=f"C{wi}", label=f"{label}, omega={w:g}")
            ax0.fill_between(s, m - h, m + h, color=f"C{wi}", alpha=0.12)
            s, m, _ = _group_ci(rw, "mean_abs_torque", "gain_scale")
            ax1.plot(s, m, ls, marker="o", ms=3, color=f"C{wi}")
        for ax in (ax0, ax1):
            ax.set_xlabel(xlabels[label] if xlabels else "gain scale (relative to the optimized / trained value)",
                          fontsize=9)
    from matplotlib.ticker import FuncFormatter

    for ax0, ax1 in axes:
        for ax in (ax0, ax1):
            ax.set_xscale("log")
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}x"))
            ax.axvline(1.0, color="k", lw=0.8)
        ax0.set_ylabel("relative cumulative progress")
        ax0.axhline(0.8, color="0.5", ls=":", lw=1)
        ax0.legend(fontsize=7, title="band: 95 % t-interval", title_fontsize=7)
        ax1.set_ylabel("mean |torque| (N·m)")
        ax1.set_yscale("log")
    fig.suptitle(title or "Sensitivity to the low-level actuator (thesis Fig. 4.5)", fontsize=10)
    fig.tight_layout()
    save(fig, path, tight=True)
