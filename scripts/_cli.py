"""Shared bits of the thin command-line scripts: one-line errors instead of tracebacks."""

from __future__ import annotations

import sys
from collections.abc import Callable

from cpgbench.errors import CpgbenchError


def run(main: Callable[[], object]) -> None:
    """Call ``main``; a :class:`CpgbenchError` (bad input) prints ``error: ...`` on one line and exits 2."""
    try:
        main()
    except CpgbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
