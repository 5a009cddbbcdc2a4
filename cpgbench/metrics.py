"""Gait and effort metrics: the thesis's gait frequency, duty factor, torque, power, cost of transport.

**Gait frequency** (thesis Sec. 4.1): 2*pi times the number of touchdowns per second per limb.

Two estimators.  :func:`gait_frequency` counts touchdowns (debounced, below) literally.
:func:`stride_frequency` (the evaluator's ``observed_omega``) counts each stride once: per limb, the period
with which the contact pattern repeats (its autocorrelation), then the median over the limbs that step.
Measured on the optimized trot CPGs, where the truth is known, touchdown counting over-reports by up to 2x
(feet that tap twice per cycle) while the stride estimate lands within 1 % of the oscillator's frequency;
both are recorded (``touchdown_omega`` and ``observed_omega``).

Chatter.  A real foot contact flickers on and off for a few control steps around touchdown and lift-off,
and a foot can bounce or scuff within a stance; counting every 0 -> 1 edge then reports up to twice the true
rate.  :func:`debounce` handles it in two stages:

1. hysteresis: the filtered contact only changes state once the raw signal has held the new value for
   ``min_hold`` consecutive steps (default 3 steps = 50 ms at dt = 0.0165 s; the shortest stance of interest,
   at omega = 25 rad/s with a period of 15 steps, lasts 4-5 steps);
2. optionally (``rel_swing > 0``; off by default) short lifts: a swing (run of 0s) shorter than ``rel_swing``
   times the limb's 75th-percentile swing length is treated as a bounce within stance and filled in.  Measured
   on the open-loop sinusoid's Ant rollouts it also removes real, irregular short steps at low omega (it
   under-counts by up to 30 %), so the default counts every swing that survives the hysteresis.

A touchdown is a 0 -> 1 edge of the filtered signal.

Partial cycles.  The episode's ends cut cycles at arbitrary phases, so the rate is not ``touchdowns / T``.
Per limb it is ``(n - 1) / (t_last - t_first)``: the number of complete stride periods between the first and
the last touchdown divided by the time they span.  A limb with fewer than 2 touchdowns has rate 0 (it did not
step).  :func:`gait_frequency` averages over limbs.
"""

from __future__ import annotations

import numpy as np

from cpgbench.errors import CpgbenchError

DEFAULT_MIN_HOLD = 3
DEFAULT_REL_SWING = 0.0


def _check_contacts(contacts) -> np.ndarray:
    c = np.asarray(contacts)
    if c.ndim != 2:
        raise CpgbenchError(f"contacts must be a (T, limbs) array of 0/1, got shape {c.shape}")
    if c.shape[0] < 1 or c.shape[1] < 1:
        raise CpgbenchError(f"contacts must have at least one step and one limb, got shape {c.shape}")
    if not np.all((c == 0) | (c == 1)):
        raise CpgbenchError("contacts must contain only 0 and 1")
    return c.astype(np.int8)


def _check_dt(dt: float) -> float:
    if not (dt > 0) or not np.isfinite(dt):
        raise CpgbenchError(f"dt must be a positive number of seconds, got {dt!r}")
    return float(dt)


def _runs(col: np.ndarray) -> list[tuple[int, int, int]]:
    """(value, start, length) of each run of equal values."""
    edges = np.flatnonzero(np.diff(col)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(col)]])
    return [(int(col[s]), int(s), int(e - s)) for s, e in zip(starts, ends)]


def debounce(contacts, min_hold: int = DEFAULT_MIN_HOLD, rel_swing: float = DEFAULT_REL_SWING) -> np.ndarray:
    """Hysteresis (``min_hold`` steps), then fill swings shorter than ``rel_swing`` x the 75th-percentile swing."""
    out = _hysteresis(contacts, min_hold)
    if rel_swing <= 0:
        return out
    for k in range(out.shape[1]):
        runs = _runs(out[:, k])
        # interior swings only: the ends are partial
        swings = [(s, n) for v, s, n in runs[1:-1] if v == 0]
        if len(swings) < 2:
            continue
        thresh = rel_swing * np.percentile([n for _, n in swings], 75)
        for s, n in swings:
            if n < thresh:
                out[s : s + n, k] = 1
    return out


def _hysteresis(contacts, min_hold: int) -> np.ndarray:
    c = _check_contacts(contacts)
    if min_hold < 1:
        raise CpgbenchError(f"min_hold must be >= 1, got {min_hold}")
    out = np.empty_like(c)
    for k in range(c.shape[1]):
        state, run, col = c[0, k], 0, c[:, k]
        for t in range(len(col)):
            if col[t] != state:
                run += 1
                if run >= min_hold:
                    state = col[t]
                    out[t - min_hold + 1 : t + 1, k] = state  # the switch happened where the run began
                    run = 0
                    continue
            else:
                run = 0
            out[t, k] = state
    return out


def touchdowns(contacts, min_hold: int = DEFAULT_MIN_HOLD, rel_swing: float = DEFAULT_REL_SWING) -> list[np.ndarray]:
    """Per limb, the step indices of touchdowns (0 -> 1 edges of the debounced contact)."""
    f = debounce(contacts, min_hold, rel_swing)
    edges = np.diff(f, axis=0) == 1
    return [np.flatnonzero(edges[:, k]) + 1 for k in range(f.shape[1])]


def limb_frequencies(
    contacts, dt: float, min_hold: int = DEFAULT_MIN_HOLD, rel_swing: float = DEFAULT_REL_SWING
) -> np.ndarray:
    """Per-limb gait angular frequency (rad/s): 2*pi * (n - 1) / (t_last - t_first), 0 if n < 2."""
    dt = _check_dt(dt)
    rates = []
    for td in touchdowns(contacts, min_hold, rel_swing):
        rates.append(0.0 if len(td) < 2 else (len(td) - 1) / ((td[-1] - td[0]) * dt))
    return 2 * np.pi * np.array(rates)


def gait_frequency(
    contacts, dt: float, min_hold: int = DEFAULT_MIN_HOLD, rel_swing: float = DEFAULT_REL_SWING
) -> float:
    """The thesis's observed gait angular frequency: 2*pi * touchdowns per second, averaged over limbs."""
    return float(limb_frequencies(contacts, dt, min_hold, rel_swing).mean())


def duty_factor(contacts, min_hold: int = DEFAULT_MIN_HOLD) -> float:
    """Fraction of time in stance (hysteresis-filtered only), averaged over limbs."""
    return float(_hysteresis(contacts, min_hold).mean())


def effort_summary(torque, joint_vel, dt: float, distance: float | None = None, mass: float | None = None) -> dict:
    """Mean |tau|, mean tau^2, mean mechanical power sum_j |tau_j * qdot_j| and cost of transport.

    ``torque`` and ``joint_vel`` are (T, joints) arrays in N*m and rad/s.  The cost of transport is
    energy / (m g d) with energy = sum_t power_t * dt; it is NaN when the distance is <= 0 or no mass is given.
    """
    tau = np.asarray(torque, dtype=float)
    qd = np.asarray(joint_vel, dtype=float)
    if tau.shape != qd.shape or tau.ndim != 2:
        raise CpgbenchError(
            f"torque and joint_vel must be (T, joints) arrays of one shape, got {tau.shape}, {qd.shape}")
    dt = _check_dt(dt)
    if len(tau) == 0:
        return {"mean_abs_torque": np.nan, "mean_sq_torque": np.nan, "mean_power": np.nan, "cost_of_transport": np.nan}
    power = np.abs(tau * qd).sum(axis=1)
    energy = float(power.sum() * dt)
    cot = energy / (mass * 9.81 * distance) if (mass and distance and distance > 0) else float("nan")
    return {
        "mean_abs_torque": float(np.abs(tau).mean()),
        "mean_sq_torque": float(np.square(tau).mean()),
        "mean_power": float(power.mean()),
        "cost_of_transport": cot,
    }


def limb_stride_frequencies(contacts, dt: float, min_hold: int = DEFAULT_MIN_HOLD, max_omega: float = 40.0,
                            rel_peak: float = 0.5) -> np.ndarray:
    """Per-limb stride angular frequency (rad/s) from the contact pattern's autocorrelation.

    A foot that taps twice in one cycle doubles the touchdown count but not the period with which its contact
    pattern repeats.  The stride period is the smallest lag (>= 2*pi / max_omega) at a local maximum of the
    autocorrelation reaching ``rel_peak`` times the largest such maximum; 0 for a limb that never changes.
    """
    dt = _check_dt(dt)
    f = _hysteresis(contacts, min_hold).astype(float)
    T = f.shape[0]
    lo = max(2, int(np.floor(2 * np.pi / max_omega / dt)))
    out = []
    for k in range(f.shape[1]):
        x = f[:, k] - f[:, k].mean()
        if T < 2 * lo + 2 or not np.any(x):
            out.append(0.0)
            continue
        acf = np.correlate(x, x, mode="full")[T - 1 :] / (x @ x)
        acf = acf * T / (T - np.arange(T))  # unbiased: long lags have fewer terms
        hi = T // 2
        seg = acf[lo:hi]
        peaks = [i for i in range(1, len(seg) - 1) if seg[i] >= seg[i - 1] and seg[i] >= seg[i + 1]]
        if not peaks:
            out.append(0.0)
            continue
        best = max(seg[i] for i in peaks)
        if best <= 0.2:
            out.append(0.0)
            continue
        i = next(i for i in peaks if seg[i] >= rel_peak * best)
        y0, y1, y2 = seg[i - 1], seg[i], seg[i + 1]
        den = y0 - 2 * y1 + y2
        lag = lo + i + (0.5 * (y0 - y2) / den if den != 0 else 0.0)
        out.append(2 * np.pi / (lag * dt))
    return np.array(out)


def stride_frequency(contacts, dt: float, min_hold: int = DEFAULT_MIN_HOLD) -> float:
    """Median over the limbs that step of :func:`limb_stride_frequencies` (0 if none steps).

    This is the evaluator's ``observed_omega``: 2*pi times strides per second per limb, robust to chatter and to
    double taps (each stride counted once), to one odd limb (the median), and to a limb that drags or never
    lifts (it does not step, so it is left out; the evaluator reports how many limbs step).
    """
    f = limb_stride_frequencies(contacts, dt, min_hold)
    f = f[f > 0]
    return float(np.median(f)) if len(f) else 0.0


def path_summary(x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> dict[str, float]:
    """Where the body went, beside the progress reward (which counts only the approach to the target, far down
    +x): ``distance_y`` (sideways drift), ``path_length`` (the length of the xy path walked) and ``net_turn``
    (the net change of heading in rad, yaw increments wrapped to (-pi, pi] and summed, so a full circle is 2 pi).
    A policy that walks but turns has a long path and a large net turn with little progress."""
    x, y, yaw = (np.asarray(v, dtype=float) for v in (x, y, yaw))
    dyaw = np.angle(np.exp(1j * np.diff(yaw))) if len(yaw) > 1 else np.zeros(0)
    return {"distance_y": float(y[-1] - y[0]) if len(y) else 0.0,
            "path_length": float(np.hypot(np.diff(x), np.diff(y)).sum()),
            "net_turn": float(dyaw.sum())}


def _spectrum(x, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Angular frequencies (rad/s) and power summed over channels of ``x`` (T x channels, or T), each channel's
    mean removed and Hann-windowed (so a sinusoid's power stays within about two bins of its frequency)."""
    dt = _check_dt(dt)
    x = np.asarray(x, dtype=float)
    x = x[:, None] if x.ndim == 1 else x
    if x.ndim != 2 or x.shape[0] < 8 or not np.all(np.isfinite(x)):
        raise CpgbenchError(f"a spectrum needs a finite T x channels signal with T >= 8, got shape {x.shape}")
    x = (x - x.mean(axis=0)) * np.hanning(x.shape[0])[:, None]
    power = (np.abs(np.fft.rfft(x, axis=0)) ** 2).sum(axis=1)
    return 2 * np.pi * np.fft.rfftfreq(x.shape[0], dt), power


def spectral_peak(x, dt: float, min_omega: float = 2.0) -> float:
    """The angular frequency (rad/s) above ``min_omega`` where ``x``'s power, summed over channels, peaks."""
    w, p = _spectrum(x, dt)
    keep = w > min_omega
    return float(w[keep][np.argmax(p[keep])]) if p[keep].any() else 0.0


def spectral_share(x, dt: float, omega: float, half_width: float = 1.0, min_omega: float = 2.0) -> float:
    """The share of ``x``'s power (summed over channels, frequencies above ``min_omega``) within ``half_width``
    rad/s of ``omega``: 1 for a signal that moves only at omega, about a^2 / (a^2 + b^2) for a sinusoid of
    amplitude a at omega beside one of amplitude b elsewhere.  On a policy's actions: how much of the motion is at
    the clock's frequency, as opposed to how fast a foot steps (the gait's dominant part)."""
    w, p = _spectrum(x, dt)
    keep = w > min_omega
    total = p[keep].sum()
    return float(p[keep & (np.abs(w - omega) <= half_width)].sum() / total) if total > 0 else 0.0


def phase_fit_min_length(harmonics: int) -> int:
    """The fewest samples :func:`phase_explained` fits with ``harmonics`` harmonics: 4 per fitted coefficient."""
    return 4 * (2 * harmonics + 1)


def phase_explained(phase, x, harmonics: int = 4) -> float:
    """The share of ``x``'s variance (T x channels, or T; summed over channels) that a function of ``phase``
    (rad, length T) explains: a least-squares fit on the Fourier features cos(k phase), sin(k phase), k = 1 ..
    ``harmonics``, made on the first half and scored on the second (1 - residual / variance there; below 0 where
    the fit does worse than the second half's own mean).  On a policy's motion: how much of it is a function of
    its clock's phase — about 1 for a gait locked to the clock, about 0 for one at another frequency."""
    phase = np.asarray(phase, dtype=float)
    x = np.asarray(x, dtype=float)
    x = x[:, None] if x.ndim == 1 else x
    n_min = phase_fit_min_length(harmonics)
    if (x.ndim != 2 or phase.shape != (x.shape[0],) or x.shape[0] < n_min or harmonics < 1
            or not (np.all(np.isfinite(x)) and np.all(np.isfinite(phase)))):
        raise CpgbenchError(f"a phase fit needs finite phase (T,) and signal (T x channels) with T >= {n_min}, "
                            f"got shapes {phase.shape} and {x.shape}")
    k = np.arange(1, harmonics + 1)
    feats = np.column_stack([np.ones(len(phase)), np.cos(phase[:, None] * k), np.sin(phase[:, None] * k)])
    h = x.shape[0] // 2
    coef, *_ = np.linalg.lstsq(feats[:h], x[:h], rcond=None)
    test = x[h:]
    var = ((test - test.mean(axis=0)) ** 2).sum()
    return float(1.0 - ((test - feats[h:] @ coef) ** 2).sum() / var) if var > 0 else float("nan")
