"""One exception type for bad input, so scripts can print a one-line message instead of a traceback."""

from __future__ import annotations


class CpgbenchError(ValueError):
    """Bad input or a bad file: the message names the problem in one line."""


def max_omega() -> float:
    """The fastest gait a controller stepped every control step can make: the Nyquist frequency pi / dt of the
    control step (190 rad/s at 0.0165 s); a commanded omega above it names no gait."""
    import math

    from cpgbench.robots import CONTROL_DT

    return math.pi / CONTROL_DT


def check_omega(omega: float) -> float:
    """Return omega as a float, or raise if it is not a positive finite number up to :func:`max_omega`."""
    try:
        w = float(omega)
    except (TypeError, ValueError) as exc:
        raise CpgbenchError(f"omega must be a number, got {omega!r}") from exc
    if not (w > 0.0) or w != w or w == float("inf"):
        raise CpgbenchError(f"omega must be a positive finite angular frequency (rad/s), got {omega!r}")
    if w > max_omega():
        from cpgbench.robots import CONTROL_DT

        raise CpgbenchError(f"omega {w:g} rad/s is above {max_omega():.0f} rad/s, the fastest cycle one control "
                            f"step per {CONTROL_DT} s can follow")
    return w


def check_omegas(omegas) -> list[float]:
    """Validate a non-empty list of omegas."""
    ws = list(omegas) if omegas is not None else []
    if not ws:
        raise CpgbenchError("the omega list is empty: give at least one omega (rad/s)")
    return [check_omega(w) for w in ws]
