"""The generated tables of README.md and docs/: each is computed from the zoo's files and written between
markers, so that prose cannot drift from data (``scripts/docs_tables.py --write``)."""

from __future__ import annotations

import json
import os

from cpgbench.errors import CpgbenchError
from cpgbench.oscillator import FORMS, R0, cycle_frequency, euler_cycle
from cpgbench.robots import CONTROL_DT
from cpgbench.zoo import glance_markdown, replace_between

BENCH_BEGIN, BENCH_END = "<!-- benchmark-table -->", "<!-- /benchmark-table -->"
EULER_BEGIN, EULER_END = "<!-- euler-table -->", "<!-- /euler-table -->"
KERNELS_BEGIN, KERNELS_END = "<!-- kernels-table -->", "<!-- /kernels-table -->"


def euler_markdown(dt: float = CONTROL_DT) -> str:
    """Eq. 2.1's cycle frequency against its Euler map's invariant circle at the control step, both forms."""
    lines = ["| form | omega | cycle_frequency (rad/s) | Euler map at dt = " + f"{dt:g} s: radius, rad/s |",
             "|---|---|---|---|"]
    for form in FORMS:
        for w in (10.0, 25.0):
            radius, freq = euler_cycle(w, dt, form=form)
            lines.append(f"| {form} | {w:g} | {cycle_frequency(w, R0, form):.2f} | {radius:.2f}, {freq:.2f} |")
    return "\n".join(lines)


def _fmt(value: float, unit: str) -> str:
    if unit == "x":
        return f"{value:.2f}x"
    if unit in ("env-steps/s", "us", "MiB"):
        return f"{value:,.0f} {unit.replace('us', 'µs')}"
    return f"{value:,.2f} {unit}"


def benchmark_markdown(path: str) -> str:
    """The rows of ``scripts/benchmark.py``'s JSON as a two-column table, in the order it measured them."""
    with open(path) as f:
        rows = json.load(f)
    lines = ["| measured | value |", "|---|---|"]
    lines += [f"| {r['row']} | {_fmt(float(r['value']), r['unit'])} |" for r in rows]
    return "\n".join(lines)


def kernels_markdown(path: str) -> str:
    """``scripts/profile_training.py --kernels``'s JSON: one minibatch step per model and way of running it, beside
    its arithmetic floor."""
    with open(path) as f:
        rows = json.load(f)["kernels"]
    lines = ["| model | run | ms per minibatch step | µs per collected sample | GFLOP per step | achieved GFLOP/s | "
             "matmul GFLOP/s here | floor µs per sample | warm-up s |", "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['model']} | {r['run']} | {r['ms_per_minibatch_step']:.2f} | {r['us_per_sample']:,.0f} | "
              f"{r['gflop_per_step']:.3f} | {r['achieved_gflops']:.1f} | {r['matmul_gflops']:.1f} | "
              f"{r['floor_us_per_sample']:,.0f} | {r['warmup_s']:.1f} |" for r in rows]
    return "\n".join(lines)


def regenerate(root: str) -> dict[str, str]:
    """path -> the file's text with its generated tables brought up to date (files that have none are left out)."""
    zoo = os.path.join(root, "zoo")
    targets = {
        os.path.join(root, "README.md"): [(lambda: glance_markdown(zoo), None)],
        os.path.join(root, "docs", "errata.md"): [(euler_markdown, (EULER_BEGIN, EULER_END))],
        os.path.join(root, "docs", "performance.md"): [
            (lambda: benchmark_markdown(os.path.join(zoo, "benchmark.json")), (BENCH_BEGIN, BENCH_END)),
            (lambda: kernels_markdown(os.path.join(zoo, "profile_kernels.json")), (KERNELS_BEGIN, KERNELS_END))],
    }
    out = {}
    for path, blocks in targets.items():
        if not os.path.exists(path):
            continue
        with open(path) as f:
            text = f.read()
        for make, markers in blocks:
            try:
                text = replace_between(text, make(), *(markers or ()))
            except ValueError as exc:
                raise CpgbenchError(f"{path}: {exc}") from None
        out[path] = text
    return out
