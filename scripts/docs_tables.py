#!/usr/bin/env python
"""Regenerate the tables of README.md and docs/ from the zoo's files, so that no number there is typed by hand:
the results at a glance (README.md, from each zoo entry's eval/eval.csv) and the benchmark table
(docs/performance.md, from zoo/benchmark.json).  Prints them; with --write replaces each table between its
markers.  tests/test_docs.py fails when a file is stale.

  python scripts/docs_tables.py --write
"""

from __future__ import annotations

import argparse
import os

from cpgbench_scripts._cli import CommandParser, HelpFormatter, run

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def make_parser() -> argparse.ArgumentParser:

    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--write", action="store_true", help="write the tables into the files (default: print them)")
    return ap


def main(argv: list[str] | None = None) -> None:
    from cpgbench.docs import regenerate

    a = make_parser().parse_args(argv)
    for path, text in regenerate(ROOT).items():
        if a.write:
            from cpgbench.io import atomic_write_text

            atomic_write_text(path, text)
            print(f"wrote {os.path.relpath(path, ROOT)}")
        else:
            print(f"== {os.path.relpath(path, ROOT)}\n{text}")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
