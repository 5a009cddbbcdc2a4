"""Joint-space CPGs, one per robot: coupled Eq. 2.1 oscillators mapped to joint target angles and tracked by
PyBullet ``POSITION_CONTROL`` (thesis Sec. 4.4).  :data:`DESIGNS` holds one default :class:`CPGDesign` per
env: a trot for AntBulletEnv-v0, a bound for HalfCheetahBulletEnv-v0; :data:`GAITS` holds every (env, gait):
the Ant's trot, pace, bound and walk, the HalfCheetah's bound.

Oscillators.  Oscillator i has a state s_i = (x_i, y_i) obeying

    s_i' = F_omega(s_i) + c * sum_{j != i} (R(theta_i - theta_j) s_j - s_i)

where F_omega is Eq. 2.1 (:func:`cpgbench.oscillator.vector_field`, ``alpha = omega/25``, ``r0 = 2.4``, either
form), R is the 2-D rotation and theta_i the gait's phase of oscillator i (``CPGDesign.phases``).  The
coupling is a diffusive phase coupling (equivalent in effect to Righetti & Ijspeert 2008's coupling through a
gait matrix): it pulls s_i towards s_j rotated by the gait's phase offset theta_i - theta_j, and it *vanishes*
on the gait (s_i = R(theta_i - theta_j) s_j for every pair), so once locked every oscillator runs on Eq. 2.1's
own limit cycle and the gait frequency is the oscillator's.  Where the offsets are 0 or pi (the trot, the pace,
both bounds) R is +-1: K_ij = +1 in phase, -1 half a period apart.  Each control step
(dt = 0.0165 s) is integrated by ``substeps`` explicit Euler steps; :meth:`CPGController.cycle_omega` is the
angular frequency of that discrete map's invariant circle (:func:`cpgbench.oscillator.euler_cycle`), which
approaches ``cycle_frequency`` as substeps grow.

Ant: the trot.  Four oscillators, one per leg (action order: 1 LF, 2 LH, 3 RH, 4 RF, see
:mod:`cpgbench.robots`), K = +1 on the same diagonal and -1 otherwise; the trot diagonals are (1, 3) = (LF, RH)
and (2, 4) = (LH, RF).  With u_i = x_i / r0 and v_i = the state rotated by the ankle phase shift,
(x cos p + y sin p) / r0:

    hip_i   = hip_sign_i   * (hip_offset   + hip_amp   * u_i)
    ankle_i = ankle_sign_i * (ankle_offset + ankle_amp * max(0, v_i))     (driven on one half of the cycle only)

front and hind legs have their own offsets and amplitudes; ``hip_sign = (-1, -1, +1, +1)`` and
``ankle_sign = (+1, -1, -1, +1)`` mirror the legs so that one set of numbers means the same motion on every
leg.  The targets are joint angles in rad, the units of the env's position-mode action space, which is the
joints' limits (Box(lower, upper), :func:`cpgbench.envs.joint_limits`: hips [-0.70, 0.70], ankles
[0.52, 1.75] or [-1.75, -0.52]).  :data:`PARAM_BOUNDS` let the targets go past the limits (the shipped
``zoo/cpg-thesis`` asks for up to 0.16 rad more at the hips; ``zoo/cpg-angular`` stays inside); the env clips
every target to the limits itself, so a ``gymnasium.wrappers.ClipAction`` in front of it changes nothing.

Ant: the other gaits.  The same four oscillators, parameters and mapping; only the coupling's phases differ.
A phase theta_i means leg i runs theta_i ahead of a leg at phase 0 (the oscillators turn counter-clockwise,
the phase arctan2(y, x) grows with time).  In action order (LF, LH, RH, RF):

    trot  (0, pi, 0, pi)          the diagonals (LF, RH) and (LH, RF) in phase, half a period apart
    pace  (0, 0, pi, pi)          the same-side legs in phase, left and right half a period apart
    bound (0, pi, pi, 0)          the front legs in phase, the hind legs in phase, half a period apart
    walk  (0, pi/2, -pi/2, pi)    a four-beat lateral-sequence walk, each leg a quarter period after the
                                  previous: LH, LF, RH, RF

Each starts on its gait: leg i at (cos theta_i, sin theta_i) * r0.  The trot runs :func:`_trot_step`, the
other gaits the general :func:`_gait_step` (the same equations, any phases).

HalfCheetah: the bound.  Two oscillators, back leg (b) and front leg (f), K_bf = K_fb = -1: s_f is pulled
towards -s_b and s_b towards -s_f, so the coupling c * (-s_f - s_b) vanishes on the bound (the legs half a
period apart).  Per leg l, with u_l = x_l / r0 and v_l = (x_l cos p_l + y_l sin p_l) / r0 (the state rotated
by the leg's phase shift p_l):

    thigh_l = thigh_offset_l + thigh_amp_l * u_l
    shin_l  = shin_offset_l  + shin_amp_l  * v_l
    foot_l  = foot_offset_l  + foot_amp_l  * v_l

in action order (bthigh, bshin, bfoot, fthigh, fshin, ffoot).  A positive angle turns a segment about +y,
swinging it backwards (towards -x, away from the walk target).  The joint limits are bthigh [-0.52, 1.05],
bshin [-0.785, 0.785], bfoot [-0.40, 0.785], fthigh [-1.5, 0.8], fshin [-1.2, 1.1], ffoot [-3.1, -0.3];
:data:`BOUND_PARAM_BOUNDS` keep the offsets inside them (ffoot's no lower than -2, a foot folded far back)
except bthigh's, which may go to -0.8 (the thigh then rests at its forward limit for part of the cycle, as the
hand-set :data:`BOUND_INITIAL_PARAMS` do), and let offset + amplitude pass them by up to the amplitude, which
the env clips.  The phase shifts range over [0, 2 pi), so that the hand-set ones (2.93 and 2.3 rad) lie well
inside the box CMA-ES starts from.  The stock HalfCheetah never terminates (there is no fall), so a cheetah
that flips over keeps running and its progress keeps counting; the evaluator's ``net_turn`` of about +-pi marks
such a flip.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import partial

import numpy as np

from cpgbench.errors import CpgbenchError, check_omega
from cpgbench.io import read_json
from cpgbench.oscillator import FORMS, R0, euler_cycle, vector_field
from cpgbench.robots import CONTROL_DT

ENV_ID = "AntBulletEnv-v0"
HIP_SIGN = np.array([-1.0, -1.0, 1.0, 1.0])
ANKLE_SIGN = np.array([1.0, -1.0, -1.0, 1.0])
FRONT = np.array([True, False, False, True])  # legs 1 (LF) and 4 (RF)
DIAGONAL = np.array([0, 1, 0, 1])  # legs 1, 3 on one diagonal; 2, 4 on the other
# each gait's phases theta_i (rad), in action order: the Ant's (LF, LH, RH, RF), the HalfCheetah's (back, front)
ANT_GAIT_PHASES: dict[str, tuple[float, ...]] = {
    "trot": (0.0, np.pi, 0.0, np.pi),  # the diagonals (LF, RH), (LH, RF) in phase, half a period apart
    "pace": (0.0, 0.0, np.pi, np.pi),  # left (LF, LH) and right (RH, RF) half a period apart
    "bound": (0.0, np.pi, np.pi, 0.0),  # front (LF, RF) and hind (LH, RH) half a period apart
    "walk": (0.0, np.pi / 2, -np.pi / 2, np.pi),  # lateral sequence LH, LF, RH, RF, a quarter period apart
}
BOUND_PHASES = (0.0, np.pi)  # the HalfCheetah's back and front leg half a period apart
DT = CONTROL_DT  # s, the control step

# name: (low, high): every optimized parameter is bounded; CMA-ES searches them scaled to [0, 1]
PARAM_BOUNDS: dict[str, tuple[float, float]] = {
    "hip_amp_front": (-0.7, 0.7),
    "hip_amp_hind": (-0.7, 0.7),
    "hip_offset_front": (-0.5, 0.5),
    "hip_offset_hind": (-0.5, 0.5),
    "ankle_amp_front": (-0.8, 0.8),
    "ankle_amp_hind": (-0.8, 0.8),
    "ankle_offset_front": (0.52, 1.75),
    "ankle_offset_hind": (0.52, 1.75),
    "ankle_phase": (-np.pi, np.pi),
}
PARAM_NAMES = tuple(PARAM_BOUNDS)
# a hand-set starting point: a modest trot (CMA-ES picks directions and sizes from here)
TROT_INITIAL_PARAMS = {
    "hip_amp_front": 0.3, "hip_amp_hind": 0.3, "hip_offset_front": 0.0, "hip_offset_hind": 0.0,
    "ankle_amp_front": 0.3, "ankle_amp_hind": 0.3, "ankle_offset_front": 1.0, "ankle_offset_hind": 1.0,
    "ankle_phase": 1.57,
}

BOUND_PARAM_BOUNDS: dict[str, tuple[float, float]] = {
    "thigh_amp_back": (-0.8, 0.8),
    "thigh_amp_front": (-0.8, 0.8),
    "thigh_offset_back": (-0.8, 1.0),
    "thigh_offset_front": (-1.0, 0.7),
    "shin_amp_back": (-0.8, 0.8),
    "shin_amp_front": (-0.8, 0.8),
    "shin_offset_back": (-0.75, 0.75),
    "shin_offset_front": (-1.0, 1.0),
    "foot_amp_back": (-0.6, 0.6),
    "foot_amp_front": (-0.6, 0.6),
    "foot_offset_back": (-0.4, 0.75),
    "foot_offset_front": (-2.0, -0.3),
    "phase_back": (0.0, 2 * np.pi),
    "phase_front": (0.0, 2 * np.pi),
}
# a hand-set starting point: a bound that moves forward at every omega in 10..25, in both forms (found by a few
# one-parameter-at-a-time sweeps of 600-1000-step episodes; CMA-ES picks directions and sizes from here)
BOUND_INITIAL_PARAMS = {
    "thigh_amp_back": -0.5, "thigh_amp_front": 0.3, "thigh_offset_back": -0.49, "thigh_offset_front": 0.0,
    "shin_amp_back": 0.4, "shin_amp_front": 0.25, "shin_offset_back": -0.2, "shin_offset_front": 0.0,
    "foot_amp_back": 0.2, "foot_amp_front": 0.05, "foot_offset_back": -0.03, "foot_offset_front": -0.6,
    "phase_back": 2.93, "phase_front": 2.3,
}


@dataclass(frozen=True)
class CPGConfig:
    form: str = "thesis"
    r0: float = R0
    coupling: float = 2.0  # c, 1/s
    substeps: int = 10
    position_gain: float = 0.3
    velocity_gain: float = 0.5
    gait: str = ""  # the coupling (GAITS); "" = the env's default design (DESIGNS)

    def __post_init__(self):
        known = sorted({g for _, g in GAITS})
        if not isinstance(self.gait, str) or (self.gait and self.gait not in known):
            raise CpgbenchError(f"unknown gait {self.gait!r}; gaits: {', '.join(known)}")
        if self.form not in FORMS:
            raise CpgbenchError(f"unknown oscillator form {self.form!r}; choose one of {', '.join(FORMS)}")
        if not (self.position_gain > 0) or not np.isfinite(self.position_gain):
            raise CpgbenchError(f"position_gain must be > 0, got {self.position_gain}")
        if self.velocity_gain < 0:
            raise CpgbenchError(f"velocity_gain must be >= 0, got {self.velocity_gain}")
        if self.substeps < 1:
            raise CpgbenchError(f"substeps must be >= 1, got {self.substeps}")


def _trot_step(state: np.ndarray, omega: float, cfg: CPGConfig) -> np.ndarray:
    """``substeps`` Euler steps of the trot's :func:`cpg_derivative` over one control step.

    Inlined on Python complex scalars (z = x + iy per leg; numpy is slower on 4-element arrays): with the
    signed diagonal sum S = z1 - z2 + z3 - z4, the coupling sum_{j != i} K_ij z_j - 3 z_i = +-S - 4 z_i.
    ``tests/test_cpg.py`` checks it against :func:`cpg_derivative`.
    """
    w = omega
    h, c, r0sq, a = DT / cfg.substeps, cfg.coupling, cfg.r0 * cfg.r0, w / 25.0
    tw = w if cfg.form == "thesis" else w * cfg.r0
    z1, z2, z3, z4 = (complex(x, y) for x, y in state)
    for _ in range(cfg.substeps):
        S = z1 - z2 + z3 - z4
        new = []
        for z, sg in ((z1, 1.0), (z2, -1.0), (z3, 1.0), (z4, -1.0)):
            r2 = z.real * z.real + z.imag * z.imag + 1e-12
            r = r2**0.5
            new.append(z + h * (complex(a * (r0sq - r2) / r, tw / r) * z + c * (sg * S - 4.0 * z)))
        z1, z2, z3, z4 = new
    return np.array([[z.real, z.imag] for z in (z1, z2, z3, z4)])


def _bound_step(state: np.ndarray, omega: float, cfg: CPGConfig) -> np.ndarray:
    """``substeps`` Euler steps of the bound's :func:`cpg_derivative` over one control step, inlined like
    :func:`_trot_step`: with S = z_b + z_f, both oscillators' coupling K z_j - z_i is -S.
    ``tests/test_cpg_halfcheetah.py`` checks it against :func:`cpg_derivative`."""
    h, c, r0sq, a = DT / cfg.substeps, cfg.coupling, cfg.r0 * cfg.r0, omega / 25.0
    tw = omega if cfg.form == "thesis" else omega * cfg.r0
    zb, zf = (complex(x, y) for x, y in state)
    for _ in range(cfg.substeps):
        cS = c * (zb + zf)
        rb2 = zb.real * zb.real + zb.imag * zb.imag + 1e-12
        rf2 = zf.real * zf.real + zf.imag * zf.imag + 1e-12
        rb, rf = rb2**0.5, rf2**0.5
        zb, zf = (zb + h * (complex(a * (r0sq - rb2) / rb, tw / rb) * zb - cS),
                  zf + h * (complex(a * (r0sq - rf2) / rf, tw / rf) * zf - cS))
    return np.array([[zb.real, zb.imag], [zf.real, zf.imag]])


def _unit(theta: float) -> complex:
    """e^(i theta), exact at multiples of pi/2 (in floating point sin(pi) is 1.2e-16, not 0)."""
    c, s = math.cos(theta), math.sin(theta)
    return complex(0.0 if abs(c) < 1e-12 else c, 0.0 if abs(s) < 1e-12 else s)


def _gait_step(state: np.ndarray, omega: float, cfg: CPGConfig, phases: tuple[float, ...] = ()) -> np.ndarray:
    """``substeps`` Euler steps of any gait's :func:`cpg_derivative` over one control step, inlined like
    :func:`_trot_step`: with e_i = e^(i theta_i) and the gait-aligned sum S = sum_j conj(e_j) z_j, the coupling
    sum_{j != i} (e_i conj(e_j) z_j - z_i) is e_i S - n z_i.  ``tests/test_gaits.py`` checks it against
    :func:`cpg_derivative` for every gait."""
    h, c, r0sq, a = DT / cfg.substeps, cfg.coupling, cfg.r0 * cfg.r0, omega / 25.0
    tw = omega if cfg.form == "thesis" else omega * cfg.r0
    rot = [_unit(t) for t in phases]
    back = [e.conjugate() for e in rot]
    n = float(len(rot))
    zs = [complex(x, y) for x, y in state]
    for _ in range(cfg.substeps):
        S = sum(b * z for b, z in zip(back, zs))
        new = []
        for z, e in zip(zs, rot):
            r2 = z.real * z.real + z.imag * z.imag + 1e-12
            r = r2**0.5
            new.append(z + h * (complex(a * (r0sq - r2) / r, tw / r) * z + c * (e * S - n * z)))
        zs = new
    return np.array([[z.real, z.imag] for z in zs])


def _trot_mapping(p: dict[str, float], r0: float) -> tuple:
    return (HIP_SIGN * np.where(FRONT, p["hip_offset_front"], p["hip_offset_hind"]),
            HIP_SIGN * np.where(FRONT, p["hip_amp_front"], p["hip_amp_hind"]) / r0,
            ANKLE_SIGN * np.where(FRONT, p["ankle_offset_front"], p["ankle_offset_hind"]),
            ANKLE_SIGN * np.where(FRONT, p["ankle_amp_front"], p["ankle_amp_hind"]) / r0,
            np.cos(p["ankle_phase"]), np.sin(p["ankle_phase"]))


def _trot_targets(m: tuple, state: np.ndarray) -> np.ndarray:
    hip_off, hip_amp, ank_off, ank_amp, cp, sp = m
    x, y = state[:, 0], state[:, 1]
    hip = hip_off + hip_amp * x
    ankle = ank_off + ank_amp * np.maximum(0.0, x * cp + y * sp)
    return np.column_stack([hip, ankle]).ravel()


def _bound_mapping(p: dict[str, float], r0: float) -> tuple:
    legs = ("back", "front")
    off = np.array([[p[f"{j}_offset_{leg}"] for j in ("thigh", "shin", "foot")] for leg in legs])  # (leg, joint)
    amp = np.array([[p[f"{j}_amp_{leg}"] for j in ("thigh", "shin", "foot")] for leg in legs]) / r0
    phase = np.array([p[f"phase_{leg}"] for leg in legs])
    return off, amp, np.cos(phase), np.sin(phase)


def _bound_targets(m: tuple, state: np.ndarray) -> np.ndarray:
    off, amp, cp, sp = m
    x, y = state[:, 0], state[:, 1]
    drive = np.column_stack([x, x * cp + y * sp, x * cp + y * sp])  # thigh: u; shin, foot: v (times r0)
    return (off + amp * drive).ravel()


@dataclass(frozen=True)
class CPGDesign:
    """One robot's CPG: its oscillators' gait phases (the coupling and the initial state), its parameters, and
    their mapping to joint targets.  ``step`` is the exact fast Euler step of :func:`cpg_derivative` (``state,
    omega, config -> state``); ``mapping(params, r0)`` precomputes what ``targets(mapped, state)`` needs for
    the action."""

    env_id: str
    gait: str  # "trot", "pace", "bound", "walk": the header of a run, the docs
    name: str  # a controller's and a run's name: f"{name}-{form}"
    param_bounds: dict[str, tuple[float, float]]
    initial_params: dict[str, float]
    phases: tuple[float, ...]  # theta_i (rad): the coupling pulls s_i towards R(theta_i - theta_j) s_j
    step: Callable[[np.ndarray, float, CPGConfig], np.ndarray]
    mapping: Callable[[dict[str, float], float], tuple]
    targets: Callable[[tuple, np.ndarray], np.ndarray]

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(self.param_bounds)

    @property
    def initial_unit_state(self) -> tuple[tuple[float, float], ...]:
        """Each oscillator at its phase on the unit circle (times r0 at reset): on the gait."""
        return tuple((z.real, z.imag) for z in map(_unit, self.phases))

    @property
    def rotations(self) -> np.ndarray:
        """(n, n, 2, 2): R(theta_i - theta_j), zero on the diagonal (exactly +-1 for offsets of 0 and pi)."""
        n = len(self.phases)
        out = np.zeros((n, n, 2, 2))
        for i, ti in enumerate(self.phases):
            for j, tj in enumerate(self.phases):
                if i != j:
                    e = _unit(ti - tj)
                    out[i, j] = [[e.real, -e.imag], [e.imag, e.real]]
        return out


def _ant_gait(gait: str, name: str, step=None) -> CPGDesign:
    phases = ANT_GAIT_PHASES[gait]
    return CPGDesign("AntBulletEnv-v0", gait, name, PARAM_BOUNDS, TROT_INITIAL_PARAMS, phases,
                     step or partial(_gait_step, phases=phases), _trot_mapping, _trot_targets)


# every (env, gait); the Ant's gaits share the trot's parameters, starting point and mapping
GAITS: dict[tuple[str, str], CPGDesign] = {(d.env_id, d.gait): d for d in (
    _ant_gait("trot", "cpg", _trot_step),
    _ant_gait("pace", "cpg-pace"),
    _ant_gait("bound", "cpg-bound"),
    _ant_gait("walk", "cpg-walk"),
    CPGDesign("HalfCheetahBulletEnv-v0", "bound", "cpg-halfcheetah", BOUND_PARAM_BOUNDS, BOUND_INITIAL_PARAMS,
              BOUND_PHASES, _bound_step, _bound_mapping, _bound_targets),
)}
# each env's default design
DESIGNS: dict[str, CPGDesign] = {env: GAITS[env, gait] for env, gait in (
    ("AntBulletEnv-v0", "trot"), ("HalfCheetahBulletEnv-v0", "bound"))}


def gaits(env_id: str) -> tuple[str, ...]:
    """The gaits defined for ``env_id``, its default first."""
    return tuple(g for e, g in GAITS if e == env_id)


def cpg_design(env_id: str, gait: str | None = None) -> CPGDesign:
    """The CPG of ``env_id`` with ``gait`` (None or "": the env's default), or a one-line error naming the envs
    that have one or the env's gaits."""
    if env_id not in DESIGNS:
        raise CpgbenchError(f"no CPG is defined for {env_id!r}; CPGs: "
                            + ", ".join(f"{d.env_id} ({d.gait})" for d in DESIGNS.values()))
    if not gait:
        return DESIGNS[env_id]
    if (env_id, gait) not in GAITS:
        raise CpgbenchError(f"no {gait!r} gait is defined for {env_id}; its gaits: {', '.join(gaits(env_id))}")
    return GAITS[env_id, gait]


def params_from_unit(z: np.ndarray, env_id: str = ENV_ID) -> dict[str, float]:
    bounds = cpg_design(env_id).param_bounds
    lo = np.array([b[0] for b in bounds.values()])
    hi = np.array([b[1] for b in bounds.values()])
    return dict(zip(bounds, map(float, lo + np.clip(z, 0, 1) * (hi - lo))))


def params_to_unit(params: dict[str, float], env_id: str = ENV_ID) -> np.ndarray:
    return np.array([(params[n] - lo) / (hi - lo) for n, (lo, hi) in cpg_design(env_id).param_bounds.items()])


def cpg_derivative(s: np.ndarray, omega: float, cfg: CPGConfig, env_id: str = ENV_ID) -> np.ndarray:
    """s: (n, 2) oscillator states -> (n, 2) derivatives: Eq. 2.1 per oscillator plus the coupling
    c * sum_{j != i} (R(theta_i - theta_j) s_j - s_i) of the design of ``env_id`` and ``cfg.gait``."""
    rot = cpg_design(env_id, cfg.gait).rotations
    f = vector_field(s, omega, r0=cfg.r0, form=cfg.form)
    pulled = np.einsum("ijab,jb->ia", rot, s)  # sum_{j != i} R(theta_i - theta_j) s_j
    return f + cfg.coupling * (pulled - (len(rot) - 1.0) * s)


def trot_phases(s: np.ndarray) -> np.ndarray:
    """Each oscillator's phase (rad), any design."""
    return np.arctan2(s[:, 1], s[:, 0])


class CPGController:
    """A robot's CPG (:data:`GAITS`) as a :class:`cpgbench.controllers.Controller` (position control).

    ``gait`` (or ``config.gait``; None or "": the env's default design) picks the coupling; a ``gait`` given
    here is stored in ``config`` so that :meth:`describe` (a cpg.json) records it."""

    control = "position"

    def __init__(self, params: dict[str, float], config: CPGConfig | None = None, name: str = "cpg",
                 provenance: dict | None = None, env_id: str = ENV_ID, gait: str | None = None):
        config = config or CPGConfig()
        if gait and gait != config.gait:
            if config.gait:
                raise CpgbenchError(f"gait {gait!r} given, but the CPG config's gait is {config.gait!r}")
            config = replace(config, gait=gait)
        design = cpg_design(env_id, config.gait)
        missing = set(design.param_names) - set(params)
        if missing:
            raise CpgbenchError(f"{env_id} {design.gait} CPG parameters missing: {', '.join(sorted(missing))}")
        self.env_id = env_id
        self.gait = design.gait
        self.params = {k: float(params[k]) for k in design.param_names}
        self.config = config
        self.name = name
        self.provenance = provenance or {}
        self._mapped = design.mapping(self.params, self.config.r0)
        self.omega = 10.0
        self.state = self.initial_state()
        self.trained_omegas: tuple[float, ...] = ()

    @property
    def design(self) -> CPGDesign:
        return GAITS[self.env_id, self.gait]

    def initial_state(self) -> np.ndarray:
        return np.array(self.design.initial_unit_state) * self.config.r0  # the gait, on the limit cycle

    def env_kwargs(self) -> dict:
        return {"control": "position", "position_gain": self.config.position_gain,
                "velocity_gain": self.config.velocity_gain}

    def reset(self, omega: float, seed: int) -> None:
        self.omega = check_omega(omega)
        self.state = self.initial_state()

    def step_oscillators(self) -> None:
        """``substeps`` Euler steps of :func:`cpg_derivative` over one control step (the design's exact fast
        step, :func:`_trot_step`, :func:`_bound_step` or :func:`_gait_step`)."""
        self.state = self.design.step(self.state, self.omega, self.config)

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.step_oscillators()
        return self.design.targets(self._mapped, self.state)

    def cycle_omega(self, omega: float) -> float:
        return euler_cycle(omega, DT / self.config.substeps, r0=self.config.r0, form=self.config.form)[1]

    def describe(self) -> dict:
        return {"name": self.name, "params": self.params, "config": asdict(self.config), **self.provenance}


def load_cpg(path: str, env_id: str | None = None) -> CPGController:
    """Load a ``cpg.json`` written by :func:`baselines.optimize.optimize` (its ``env`` picks the design; a file
    without one is the Ant's); one-line errors for bad files and for a file of another env than ``env_id``.

    Checked field by field (:mod:`cpgbench.schema`), each error naming the file and the field: ``params`` holds
    the design's parameters and no other, each a finite number inside its ``param_bounds`` (within 1e-9, so
    that a value clipped to a bound passes); ``config`` holds :class:`CPGConfig`'s fields only (any it lacks
    take their defaults), ``form`` one of :data:`FORMS`, ``r0`` and ``position_gain`` > 0, ``coupling`` and
    ``velocity_gain`` >= 0, ``substeps`` a whole number >= 1; ``env`` and ``name`` strings; ``optimize.omegas``
    a list of numbers."""
    from cpgbench.schema import field, require_keys, require_list, require_number, require_object, require_string

    data = read_json(path, "CPG file not found: {path}", "{path} is not a CPG JSON file ({exc})")
    if not isinstance(data, dict) or "params" not in data or "config" not in data:
        raise CpgbenchError(f"{path} is not a cpg.json (needs 'params' and 'config')")
    file_env = require_string(data.get("env", ENV_ID), field(f"{path}:", "env"))
    if env_id is not None and env_id != file_env:
        raise CpgbenchError(f"{path} is a CPG for {file_env}, not for {env_id}")
    if file_env not in DESIGNS:
        raise CpgbenchError(f"{path} is a CPG for {file_env}, which has no CPG design "
                            f"(CPGs: {', '.join(DESIGNS)})")
    at_params, at_config, at_optimize = (field(f"{path}:", k) for k in ("params", "config", "optimize"))
    params = require_object(data["params"], at_params)
    config = require_object(data["config"], at_config)
    cfg_keys = set(CPGConfig.__dataclass_fields__)
    require_keys(config, at_config, optional=cfg_keys | {"gait"})  # gait: CPGConfig checks it
    if "form" in config:
        require_string(config["form"], field(at_config, "form"), FORMS)
    for key, bounds in (("r0", dict(lo=0.0, lo_open=True)), ("coupling", dict(lo=0.0)),
                        ("substeps", dict(lo=1, integer=True)), ("position_gain", dict(lo=0.0, lo_open=True)),
                        ("velocity_gain", dict(lo=0.0))):
        if key in config:
            require_number(config[key], field(at_config, key), **bounds)
    name = require_string(data.get("name", "cpg"), field(f"{path}:", "name"))
    optimize = require_object(data.get("optimize", {}), at_optimize)
    omegas = require_list(optimize.get("omegas", ()), field(at_optimize, "omegas"))
    for i, w in enumerate(omegas):
        require_number(w, field(field(at_optimize, "omegas"), i))
    try:
        cfg = CPGConfig(**{k: v for k, v in config.items() if k in cfg_keys})
        design = cpg_design(file_env, getattr(cfg, "gait", None))
    except CpgbenchError as exc:
        raise CpgbenchError(f"{path}: {exc}") from None
    missing = sorted(set(design.param_names) - set(params))
    if missing:
        raise CpgbenchError(f"{path}: {file_env} {design.gait} CPG parameters missing: {', '.join(missing)}")
    require_keys(params, at_params, optional=design.param_names)  # no parameter of another design
    for key, (lo, hi) in design.param_bounds.items():
        require_number(params[key], field(at_params, key), lo, hi, tol=1e-9)
    prov = {k: data[k] for k in ("provenance", "best_fitness", "per_omega_progress") if k in data}
    try:
        ctrl = CPGController(params, cfg, name=name, provenance={"file": path, **prov}, env_id=file_env)
    except CpgbenchError as exc:
        raise CpgbenchError(f"{path}: {exc}") from None
    ctrl.trained_omegas = tuple(omegas)
    return ctrl
