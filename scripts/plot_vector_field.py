#!/usr/bin/env python
"""The Eq. 2.1 vector field with trajectories converging to the limit cycle (thesis Fig. 2.2), and the
effect of omega and alpha (Fig. 2.3)."""

from __future__ import annotations

import argparse
import os

from cpgbench_scripts._cli import CommandParser, HelpFormatter, run


def make_parser() -> argparse.ArgumentParser:

    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--form", choices=["thesis", "angular"], default="thesis",
                    help="Eq. 2.1 as printed (turns at omega / r0) or in its angular form (turns at omega)")
    ap.add_argument("--out", default="runs/figures", help="the figures' folder")
    return ap


def main(argv: list[str] | None = None) -> None:
    from cpgbench.plots import vector_field_figures

    a = make_parser().parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    for p in vector_field_figures(a.out, a.form):
        print(f"wrote {p}")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
