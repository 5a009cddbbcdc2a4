"""Joint-space CPGs, one per robot: coupled Eq. 2.1 oscillators mapped to joint target angles and tracked by
PyBullet ``POSITION_CONTROL`` (thesis Sec. 4.4).  :data:`DESIGNS` holds one :class:`CPGDesign` per env: a trot
for AntBulletEnv-v0, a bound for HalfCheetahBulletEnv-v0.

Oscillators.  Oscillator i has a state s_i = (x_i, y_i) obeying

    s_i' = F_omega(s_i) + c * sum_{j != i} (K_ij s_j - s_i),        K_ij = +1 (in phase) or -1 (anti-phase)

where F_omega is Eq. 2.1 (:func:`cpgbench.oscillator.vector_field`, ``alpha = omega/25``, ``r0 = 2.4``, either
form).  The coupling is a diffusive phase coupling (equivalent in effect to Righetti & Ijspeert 2008's
coupling through a +/-1 gait matrix): it pulls s_j towards s_i where K_ij = +1 and towards -s_i (half a period
away) where K_ij = -1, and it *vanishes* on the gait (s_j = K_ij s_i for every pair), so once locked every
oscillator runs on Eq. 2.1's own limit cycle and the gait frequency is the oscillator's.  Each control step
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

from collections.abc import Callable
from dataclasses import asdict, dataclass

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
TROT_K = np.where(DIAGONAL[:, None] == DIAGONAL[None, :], 1.0, -1.0) - np.eye(4) * 1.0  # diag unused
BOUND_K = np.array([[0.0, -1.0], [-1.0, 0.0]])  # back and front leg half a period apart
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

    def __post_init__(self):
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
    """One robot's CPG: its oscillators' coupling and initial state, its parameters, and their mapping to joint
    targets.  ``step`` is the exact fast Euler step of :func:`cpg_derivative` (``state, omega, config ->
    state``); ``mapping(params, r0)`` precomputes what ``targets(mapped, state)`` needs for the action."""

    env_id: str
    gait: str  # "trot", "bound": the header of a run, the docs
    name: str  # a controller's and a run's name: f"{name}-{form}"
    param_bounds: dict[str, tuple[float, float]]
    initial_params: dict[str, float]
    initial_unit_state: tuple[tuple[float, float], ...]  # on the unit circle; times r0 at reset
    coupling_matrix: tuple[tuple[float, ...], ...]  # K_ij, zero diagonal
    step: Callable[[np.ndarray, float, CPGConfig], np.ndarray]
    mapping: Callable[[dict[str, float], float], tuple]
    targets: Callable[[tuple, np.ndarray], np.ndarray]

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(self.param_bounds)

    @property
    def k(self) -> np.ndarray:
        return np.array(self.coupling_matrix)


DESIGNS: dict[str, CPGDesign] = {d.env_id: d for d in (
    CPGDesign("AntBulletEnv-v0", "trot", "cpg", PARAM_BOUNDS, TROT_INITIAL_PARAMS,
              ((1.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (-1.0, 0.0)), tuple(map(tuple, TROT_K)),
              _trot_step, _trot_mapping, _trot_targets),
    CPGDesign("HalfCheetahBulletEnv-v0", "bound", "cpg-halfcheetah", BOUND_PARAM_BOUNDS, BOUND_INITIAL_PARAMS,
              ((1.0, 0.0), (-1.0, 0.0)), tuple(map(tuple, BOUND_K)), _bound_step, _bound_mapping, _bound_targets),
)}


def cpg_design(env_id: str) -> CPGDesign:
    """The CPG of ``env_id``, or a one-line error naming the envs that have one."""
    if env_id not in DESIGNS:
        raise CpgbenchError(f"no CPG is defined for {env_id!r}; CPGs: "
                            + ", ".join(f"{d.env_id} ({d.gait})" for d in DESIGNS.values()))
    return DESIGNS[env_id]


def params_from_unit(z: np.ndarray, env_id: str = ENV_ID) -> dict[str, float]:
    bounds = cpg_design(env_id).param_bounds
    lo = np.array([b[0] for b in bounds.values()])
    hi = np.array([b[1] for b in bounds.values()])
    return dict(zip(bounds, map(float, lo + np.clip(z, 0, 1) * (hi - lo))))


def params_to_unit(params: dict[str, float], env_id: str = ENV_ID) -> np.ndarray:
    return np.array([(params[n] - lo) / (hi - lo) for n, (lo, hi) in cpg_design(env_id).param_bounds.items()])


def cpg_derivative(s: np.ndarray, omega: float, cfg: CPGConfig, env_id: str = ENV_ID) -> np.ndarray:
    """s: (n, 2) oscillator states -> (n, 2) derivatives (Eq. 2.1 per oscillator + the gait's coupling)."""
    k = cpg_design(env_id).k
    f = vector_field(s, omega, r0=cfg.r0, form=cfg.form)
    pulled = k @ s  # sum_{j != i} K_ij s_j (the diagonal of K is 0)
    return f + cfg.coupling * (pulled - (len(k) - 1.0) * s)


def trot_phases(s: np.ndarray) -> np.ndarray:
    """Each oscillator's phase (rad), any design."""
    return np.arctan2(s[:, 1], s[:, 0])


class CPGController:
    """A robot's CPG (:data:`DESIGNS`) as a :class:`cpgbench.controllers.Controller` (position control)."""

    control = "position"

    def __init__(self, params: dict[str, float], config: CPGConfig | None = None, name: str = "cpg",
                 provenance: dict | None = None, env_id: str = ENV_ID):
        design = cpg_design(env_id)
        missing = set(design.param_names) - set(params)
        if missing:
            raise CpgbenchError(f"{env_id} {design.gait} CPG parameters missing: {', '.join(sorted(missing))}")
        self.env_id = env_id
        self.params = {k: float(params[k]) for k in design.param_names}
        self.config = config or CPGConfig()
        self.name = name
        self.provenance = provenance or {}
        self._mapped = design.mapping(self.params, self.config.r0)
        self.omega = 10.0
        self.state = self.initial_state()
        self.trained_omegas: tuple[float, ...] = ()

    @property
    def design(self) -> CPGDesign:
        return DESIGNS[self.env_id]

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
        step, :func:`_trot_step` or :func:`_bound_step`)."""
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
    without one is the Ant's); one-line errors for bad files and for a file of another env than ``env_id``."""
    data = read_json(path, "CPG file not found: {path}", "{path} is not a CPG JSON file ({exc})")
    if not isinstance(data, dict) or "params" not in data or "config" not in data:
        raise CpgbenchError(f"{path} is not a cpg.json (needs 'params' and 'config')")
    file_env = data.get("env", ENV_ID)
    if env_id is not None and env_id != file_env:
        raise CpgbenchError(f"{path} is a CPG for {file_env}, not for {env_id}")
    if file_env not in DESIGNS:
        raise CpgbenchError(f"{path} is a CPG for {file_env}, which has no CPG design "
                            f"(CPGs: {', '.join(DESIGNS)})")
    if not isinstance(data["params"], dict) or not isinstance(data["config"], dict):
        raise CpgbenchError(f"{path} is not a cpg.json ('params' and 'config' must be objects)")
    cfg_keys = set(CPGConfig.__dataclass_fields__)
    cfg = CPGConfig(**{k: v for k, v in data["config"].items() if k in cfg_keys})
    prov = {k: data[k] for k in ("provenance", "best_fitness", "per_omega_progress") if k in data}
    try:
        ctrl = CPGController(data["params"], cfg, name=data.get("name", "cpg"), provenance={"file": path, **prov},
                             env_id=file_env)
    except CpgbenchError as exc:
        raise CpgbenchError(f"{path}: {exc}") from None
    ctrl.trained_omegas = tuple(data.get("optimize", {}).get("omegas", ()))
    return ctrl
