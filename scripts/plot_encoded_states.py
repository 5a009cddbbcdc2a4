#!/usr/bin/env python
"""The encoded-state trajectory of a learned policy, one panel per (x, y) pair, over the limit cycle of radius
r0 (thesis Fig. 4.3), with how close it stays (|r - r0| / r0) and how fast it turns (vs cycle_frequency)."""

from __future__ import annotations

import argparse
import os

from cpgbench_scripts._cli import CommandParser, HelpFormatter, load_controller, run


def make_parser() -> argparse.ArgumentParser:

    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--checkpoint", required=True, help="a CVAE or VAE policy's checkpoint.pt")
    ap.add_argument("--omega", type=float, default=10.0, help="commanded omega (rad/s)")
    ap.add_argument("--steps", type=int, default=500, help="control steps of the episode (0.0165 s each)")
    ap.add_argument("--reset-seed", type=int, default=0, help="the episode's reset seed")
    ap.add_argument("--out", required=True, help="the figures' folder")
    return ap


def main(argv: list[str] | None = None) -> None:
    import numpy as np

    from cpgbench import plots
    from cpgbench.io import atomic_write_json
    from cpgbench.oscillator import euler_cycle
    from cpgbench.robots import CONTROL_DT as DT
    from learned.analysis import encoded_rotation

    a = make_parser().parse_args(argv)
    ctrl = load_controller("learned", a.checkpoint)
    if ctrl.agent.rep is None:
        from cpgbench.errors import CpgbenchError

        raise CpgbenchError(f"{a.checkpoint} is an MLP policy: it has no encoded state")
    m = encoded_rotation(ctrl, a.omega, a.steps, a.reset_seed)
    S, r0 = m.pop("states"), ctrl.cfg.r0
    x, y = S[:, 0::2], S[:, 1::2]
    rel = np.array(m["mean_rel_radius_error"])  # per pair, measured by encoded_rotation
    ang_vel = np.array(m["angular_velocity"])
    metrics = {**m, "cycle_frequency": m["cycle_omega"],
               "euler_map_frequency": euler_cycle(a.omega, DT, r0=r0, form=ctrl.cfg.oscillator)[1]}
    n = x.shape[1]
    cols = 7 if n > 8 else n
    rows = int(np.ceil(n / cols))
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 2.3 * rows), squeeze=False)
    t = np.linspace(0, 2 * np.pi, 100)
    for k in range(rows * cols):
        ax = axes.flat[k]
        if k >= n:
            ax.axis("off")
            continue
        ax.plot(r0 * np.cos(t), r0 * np.sin(t), "k:", lw=1)
        ax.plot(x[:, k], y[:, k], lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"pair {k}: |dr|/r0={rel[k]:.2f}, w={ang_vel[k]:.1f}", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"encoded states, omega={a.omega:g} (cycle_frequency {metrics['cycle_frequency']:.2f} rad/s)")
    fig.tight_layout()
    os.makedirs(a.out, exist_ok=True)
    plots.save(fig, os.path.join(a.out, f"encoded_states_omega{a.omega:g}.png"))
    atomic_write_json(os.path.join(a.out, f"encoded_states_omega{a.omega:g}.json"), metrics)
    print(f"mean |r - r0|/r0 per pair: {np.round(rel, 2).tolist()}")
    print(f"angular velocity per pair (rad/s): {np.round(ang_vel.astype(float), 2).tolist()} vs cycle_frequency "
          f"{metrics['cycle_frequency']:.2f}")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
