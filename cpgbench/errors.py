"""One exception type for bad input, so scripts can print a one-line message instead of a traceback."""

from __future__ import annotations


class CpgbenchError(ValueError):
    """Bad input or a bad file: the message names the problem in one line."""


def check_omega(omega: float) -> float:
    """Return omega as a float, or raise if it is not a positive finite number."""
    try:
        w = float(omega)
    except (TypeError, ValueError) as exc:
        raise CpgbenchError(f"omega must be a number, got {omega!r}") from exc
    if not (w > 0.0) or w != w or w == float("inf"):
        raise CpgbenchError(f"omega must be a positive finite angular frequency (rad/s), got {omega!r}")
    return w


def check_omegas(omegas) -> list[float]:
    """Validate a non-empty list of omegas."""
    ws = list(omegas) if omegas is not None else []
    if not ws:
        raise CpgbenchError("the omega list is empty: give at least one omega (rad/s)")
    return [check_omega(w) for w in ws]
