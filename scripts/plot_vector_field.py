#!/usr/bin/env python
"""The Eq. 2.1 vector field with trajectories converging to the limit cycle (thesis Fig. 2.2), and the
effect of omega and alpha (Fig. 2.3)."""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _cli import run  # noqa: E402


def main() -> None:
    from cpgbench.plots import vector_field_figures

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--form", choices=["thesis", "angular"], default="thesis")
    ap.add_argument("--out", default="runs/figures")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    for p in vector_field_figures(a.out, a.form):
        print(f"wrote {p}")


if __name__ == "__main__":
    run(main)
