"""The zoo's results at a glance: for each robot, the best shipped entry of each family (the CPG, the learned
(C)VAE family, plain PPO), computed from the entries' own files so that no number is typed by hand.

An entry is a folder ``zoo/<name>/`` with ``eval/eval.csv`` (``scripts/evaluate.py``'s records) and either a
``cpg.json`` (a CPG) or a ``config.json`` (a learned policy: its ``variant`` says the family).  "Best" is the
entry with the highest worst-case progress (the minimum over the evaluated omegas of the mean progress over
reset seeds) among those of its family whose gait follows omega (observed gait frequency monotonic in omega,
slope >= 0.5 against the cycle frequency: a CPG or learned family that steps at one frequency whatever omega is
not what the family is for), or among all when none does; plain PPO has no omega input and is ranked by
progress alone.  Entries trained at a single omega are not families and are left out.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cpgbench.evaluator import read_csv
from cpgbench.stats import mean_ci, tracking

ROBOTS = ("AntBulletEnv-v0", "HalfCheetahBulletEnv-v0")
FAMILIES = ("CPG", "learned family", "plain PPO")
BEGIN, END = "<!-- glance-table -->", "<!-- /glance-table -->"


@dataclass(frozen=True)
class Glance:
    """One entry's headline numbers (progress per 1000 control steps, torque in N·m)."""

    name: str
    env_id: str
    family: str
    what: str
    worst_omega: float
    worst_mean: float
    worst_ci: float  # half-width of the 95 % t-interval over the reset seeds at the worst omega
    n_seeds: int
    mean_progress: float
    falls: int
    episodes: int
    slope: float  # observed vs cycle gait frequency over the per-omega means (cpgbench.stats.tracking)
    mean_abs_torque: float
    modulates: bool = False  # observed gait frequency monotonic in omega with slope >= 0.5 vs the cycle frequency


def _family(entry: str) -> tuple[str, dict] | None:
    if os.path.exists(os.path.join(entry, "cpg.json")):
        with open(os.path.join(entry, "cpg.json")) as f:
            return "CPG", json.load(f)
    if os.path.exists(os.path.join(entry, "config.json")):
        with open(os.path.join(entry, "config.json")) as f:
            cfg = json.load(f)
        prov = os.path.join(entry, "provenance.json")
        if os.path.exists(prov):  # the steps the shipped checkpoint trained, not the run's budget
            with open(prov) as f:
                cfg = {**cfg, "timesteps": json.load(f).get("timesteps", cfg.get("timesteps"))}
        if cfg.get("variant") == "mlp":
            return "plain PPO", cfg
        if cfg.get("omega_range") or len(cfg.get("omegas", ())) > 1:
            return "learned family", cfg
    return None


def cpg_gait(cpg_json: dict) -> str:
    """The gait a stored cpg.json's CPG design makes (``baselines.cpg.GAITS``): its config's ``gait``, or the env's
    default, the Ant's trot, the HalfCheetah's bound."""
    cfg = cpg_json.get("config")
    if isinstance(cfg, dict) and isinstance(cfg.get("gait"), str) and cfg["gait"]:
        return cfg["gait"]
    return "bound" if cpg_json.get("env", "AntBulletEnv-v0") == "HalfCheetahBulletEnv-v0" else "trot"


def _what(family: str, cfg: dict) -> str:
    if family == "CPG":
        c = cfg.get("config", cfg)
        return f"{cpg_gait(cfg)} CPG, Eq. 2.1 {c.get('form', 'thesis')} form"
    if family == "plain PPO":
        return f"MLP PPO, {cfg['timesteps'] / 1e6:.2g}M steps"
    p = (f"U({cfg['omega_range'][0]:g}, {cfg['omega_range'][1]:g})" if cfg.get("omega_range")
         else "{" + ", ".join(f"{w:g}" for w in cfg["omegas"]) + "}")
    # the clock recipe's beta weighs its normalized term (the thesis's weighs the raw one: not comparable)
    beta = f", beta {cfg['beta']:g}" if cfg.get("recipe") == "clock" else ""
    return f"{cfg['variant'].upper()}, p(omega) {p}{beta}, {cfg['timesteps'] / 1e6:.2g}M steps"


def glance(entry: str) -> Glance | None:
    """The headline numbers of one zoo entry, or None when it is not a family with an evaluation."""
    fam = _family(entry)
    csv_path = os.path.join(entry, "eval", "eval.csv")
    if fam is None or not os.path.exists(csv_path):
        return None
    family, cfg = fam
    recs = read_csv(csv_path)
    by = {}
    for r in recs:
        by.setdefault(float(r["omega"]), []).append(float(r["progress_return"]) * 1000.0 / float(r["steps"]))
    means = {w: mean_ci(v) for w, v in by.items()}
    worst = min(means, key=lambda w: means[w][0])
    t = _tracking(recs)
    return Glance(
        name=os.path.basename(os.path.normpath(entry)), env_id=str(recs[0]["env"]), family=family,
        what=_what(family, cfg), worst_omega=worst, worst_mean=means[worst][0], worst_ci=means[worst][1],
        n_seeds=len(by[worst]), mean_progress=float(np.mean([m for m, _ in means.values()])),
        falls=sum(bool(r["fell"]) for r in recs), episodes=len(recs), slope=t["slope_vs_cycle"],
        mean_abs_torque=float(np.mean([float(r["mean_abs_torque"]) for r in recs])),
        modulates=family != "plain PPO" and _modulates(t))


def _tracking(records: Sequence[dict]) -> dict:
    """``cpgbench.stats.tracking`` of an entry's episodes: one slope, of the per-omega mean observed gait
    frequency against the per-omega mean cycle frequency, for both the glance's column and its bar."""
    return tracking([{k: float(r[k]) for k in ("omega", "observed_omega", "cycle_omega")} for r in records])


def _modulates(t: dict) -> bool:
    return bool(t["monotonic"]) and np.isfinite(t["slope_vs_cycle"]) and t["slope_vs_cycle"] >= 0.5


def best_entries(zoo: str) -> dict[tuple[str, str], Glance]:
    """(robot, family) -> the entry with the highest worst-case progress, those whose gait follows omega first."""
    best: dict[tuple[str, str], Glance] = {}
    for name in sorted(os.listdir(zoo)):
        g = glance(os.path.join(zoo, name))
        if g is None:
            continue
        key = (g.env_id, g.family)
        if key not in best or (g.modulates, g.worst_mean) > (best[key].modulates, best[key].worst_mean):
            best[key] = g
    return best


def _slope_text(g: Glance) -> str:
    return "— (no omega input)" if g.family == "plain PPO" or not np.isfinite(g.slope) else f"{g.slope:.2f}"


def _num(x: float) -> str:
    return f"{x:,.0f}"


def glance_markdown(zoo: str, link_prefix: str = "zoo/") -> str:
    """The results-at-a-glance table (GitHub-flavoured markdown), one row per robot and family."""
    best = best_entries(zoo)
    head = ["robot", "family", "best entry", "what it is", "worst omega: progress / 1000 steps (95 % CI)",
            "mean over omegas", "falls", "gait slope vs cycle", "mean abs torque (N·m)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for env in ROBOTS:
        robot = env.replace("BulletEnv-v0", "")
        for fam in FAMILIES:
            g = best.get((env, fam))
            if g is None:
                lines.append(f"| {robot} | {fam} | not shipped yet | | | | | | |")
                continue
            lines.append(
                f"| {robot} | {fam} | [{g.name}]({link_prefix}{g.name}/) | {g.what} | "
                f"{_num(g.worst_mean)} ± {_num(g.worst_ci)} at omega {g.worst_omega:g} (n = {g.n_seeds}) | "
                f"{_num(g.mean_progress)} | {g.falls} of {g.episodes} | {_slope_text(g)} | {_num(g.mean_abs_torque)} |")
    return "\n".join(lines)


def replace_between(text: str, block: str, begin: str = BEGIN, end: str = END) -> str:
    """``text`` with what lies between the ``begin`` and ``end`` markers replaced by ``block``."""
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"markers {begin} ... {end} not found")
    return text[: i + len(begin)] + "\n" + block + "\n" + text[j:]
