"""A joint-space trot CPG for the Ant: four coupled Eq. 2.1 oscillators, one per leg, mapped to hip and ankle
target angles and tracked by PyBullet ``POSITION_CONTROL`` (thesis Sec. 4.4).

Oscillators.  Leg i (action order: 1 LF, 2 LH, 3 RH, 4 RF, see :mod:`cpgbench.robots`) has a state
s_i = (x_i, y_i) obeying

    s_i' = F_omega(s_i) + c * sum_{j != i} (K_ij s_j - s_i),        K_ij = +1 (same diagonal), -1 (otherwise)

where F_omega is Eq. 2.1 (:func:`cpgbench.oscillator.vector_field`, ``alpha = omega/25``, ``r0 = 2.4``, either
form).  The coupling is a diffusive phase coupling (equivalent in effect to Righetti & Ijspeert 2008's
coupling through the +/-1 trot matrix): it pulls s_j towards s_i for legs of the same diagonal and towards
-s_i (half a period away) for the others, and it *vanishes* on the trot, so once locked every leg runs on
Eq. 2.1's own limit cycle and the gait frequency is the oscillator's.  The trot diagonals are (1, 3) = (LF, RH)
and (2, 4) = (LH, RF).  Each control step (dt = 0.0165 s) is integrated by ``substeps`` explicit Euler
steps; :meth:`CPGController.cycle_omega` is the angular frequency of that discrete map's invariant circle
(:func:`cpgbench.oscillator.euler_cycle`), which approaches ``cycle_frequency`` as substeps grow.

Mapping.  With u_i = x_i / r0 and v_i = the state rotated by the ankle phase shift, (x cos p + y sin p) / r0:

    hip_i   = hip_sign_i   * (hip_offset   + hip_amp   * u_i)
    ankle_i = ankle_sign_i * (ankle_offset + ankle_amp * max(0, v_i))     (driven on one half of the cycle only)

front and hind legs have their own offsets and amplitudes; ``hip_sign = (-1, -1, +1, +1)`` and
``ankle_sign = (+1, -1, -1, +1)`` mirror the legs so that one set of numbers means the same motion on every
leg.

Actions.  The targets are joint angles in rad, the units of the env's position-mode action space, which is
the joints' limits (Box(lower, upper), :func:`cpgbench.envs.joint_limits`: hips [-0.70, 0.70], ankles
[0.52, 1.75] or [-1.75, -0.52]).  :data:`PARAM_BOUNDS` let the targets go past the limits (the shipped
``zoo/cpg-thesis`` asks for up to 0.16 rad more at the hips; ``zoo/cpg-angular`` stays inside); the env clips
every target to the limits itself, so a ``gymnasium.wrappers.ClipAction`` in front of it changes nothing.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np

from cpgbench.errors import CpgbenchError, check_omega
from cpgbench.oscillator import FORMS, R0, euler_cycle, vector_field
from cpgbench.robots import CONTROL_DT

ENV_ID = "AntBulletEnv-v0"
HIP_SIGN = np.array([-1.0, -1.0, 1.0, 1.0])
ANKLE_SIGN = np.array([1.0, -1.0, -1.0, 1.0])
FRONT = np.array([True, False, False, True])  # legs 1 (LF) and 4 (RF)
DIAGONAL = np.array([0, 1, 0, 1])  # legs 1, 3 on one diagonal; 2, 4 on the other
TROT_K = np.where(DIAGONAL[:, None] == DIAGONAL[None, :], 1.0, -1.0) - np.eye(4) * 1.0  # diag unused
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


def params_from_unit(z: np.ndarray) -> dict[str, float]:
    lo = np.array([b[0] for b in PARAM_BOUNDS.values()])
    hi = np.array([b[1] for b in PARAM_BOUNDS.values()])
    return dict(zip(PARAM_NAMES, map(float, lo + np.clip(z, 0, 1) * (hi - lo))))


def params_to_unit(params: dict[str, float]) -> np.ndarray:
    return np.array([(params[n] - lo) / (hi - lo) for n, (lo, hi) in PARAM_BOUNDS.items()])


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


def cpg_derivative(s: np.ndarray, omega: float, cfg: CPGConfig) -> np.ndarray:
    """s: (4, 2) leg states -> (4, 2) derivatives (Eq. 2.1 per leg + the trot coupling)."""
    f = vector_field(s, omega, r0=cfg.r0, form=cfg.form)
    pulled = TROT_K @ s  # sum_{j != i} K_ij s_j (the diagonal of TROT_K is 0)
    return f + cfg.coupling * (pulled - 3.0 * s)


def trot_phases(s: np.ndarray) -> np.ndarray:
    return np.arctan2(s[:, 1], s[:, 0])


class CPGController:
    """The trot CPG as a :class:`cpgbench.controllers.Controller` (position control)."""

    control = "position"
    env_id = ENV_ID

    def __init__(self, params: dict[str, float], config: CPGConfig | None = None, name: str = "cpg",
                 provenance: dict | None = None):
        missing = set(PARAM_NAMES) - set(params)
        if missing:
            raise CpgbenchError(f"CPG parameters missing: {', '.join(sorted(missing))}")
        self.params = {k: float(params[k]) for k in PARAM_NAMES}
        self.config = config or CPGConfig()
        self.name = name
        self.provenance = provenance or {}
        p = self.params
        self._hip_off = HIP_SIGN * np.where(FRONT, p["hip_offset_front"], p["hip_offset_hind"])
        self._hip_amp = HIP_SIGN * np.where(FRONT, p["hip_amp_front"], p["hip_amp_hind"]) / self.config.r0
        self._ank_off = ANKLE_SIGN * np.where(FRONT, p["ankle_offset_front"], p["ankle_offset_hind"])
        self._ank_amp = ANKLE_SIGN * np.where(FRONT, p["ankle_amp_front"], p["ankle_amp_hind"]) / self.config.r0
        self._cp, self._sp = np.cos(p["ankle_phase"]), np.sin(p["ankle_phase"])
        self.omega = 10.0
        self.state = self.initial_state()
        self.trained_omegas: tuple[float, ...] = ()

    def initial_state(self) -> np.ndarray:
        r0 = self.config.r0
        return np.array([[r0, 0.0], [-r0, 0.0], [r0, 0.0], [-r0, 0.0]])  # the trot, on the limit cycle

    def env_kwargs(self) -> dict:
        return {"control": "position", "position_gain": self.config.position_gain,
                "velocity_gain": self.config.velocity_gain}

    def reset(self, omega: float, seed: int) -> None:
        self.omega = check_omega(omega)
        self.state = self.initial_state()

    def step_oscillators(self) -> None:
        """``substeps`` Euler steps of :func:`cpg_derivative` over one control step.

        Inlined on Python complex scalars (z = x + iy per leg; numpy is slower on 4-element arrays): with the
        signed diagonal sum S = z1 - z2 + z3 - z4, the coupling sum_{j != i} K_ij z_j - 3 z_i = +-S - 4 z_i.
        ``tests/test_cpg.py`` checks it against :func:`cpg_derivative`.
        """
        cfg, w = self.config, self.omega
        h, c, r0sq, a = DT / cfg.substeps, cfg.coupling, cfg.r0 * cfg.r0, w / 25.0
        tw = w if cfg.form == "thesis" else w * cfg.r0
        z1, z2, z3, z4 = (complex(x, y) for x, y in self.state)
        for _ in range(cfg.substeps):
            S = z1 - z2 + z3 - z4
            new = []
            for z, sg in ((z1, 1.0), (z2, -1.0), (z3, 1.0), (z4, -1.0)):
                r2 = z.real * z.real + z.imag * z.imag + 1e-12
                r = r2**0.5
                new.append(z + h * (complex(a * (r0sq - r2) / r, tw / r) * z + c * (sg * S - 4.0 * z)))
            z1, z2, z3, z4 = new
        self.state = np.array([[z.real, z.imag] for z in (z1, z2, z3, z4)])

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.step_oscillators()
        x, y = self.state[:, 0], self.state[:, 1]
        hip = self._hip_off + self._hip_amp * x
        ankle = self._ank_off + self._ank_amp * np.maximum(0.0, x * self._cp + y * self._sp)
        return np.column_stack([hip, ankle]).ravel()

    def cycle_omega(self, omega: float) -> float:
        return euler_cycle(omega, DT / self.config.substeps, r0=self.config.r0, form=self.config.form)[1]

    def describe(self) -> dict:
        return {"name": self.name, "params": self.params, "config": asdict(self.config), **self.provenance}


def load_cpg(path: str, env_id: str | None = None) -> CPGController:
    """Load a ``cpg.json`` written by :func:`baselines.optimize.optimize`; one-line errors for bad files."""
    try:
        with open(path) as f:
            data = json.load(f)
    except FileNotFoundError:
        raise CpgbenchError(f"CPG file not found: {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CpgbenchError(f"{path} is not a CPG JSON file ({exc})") from None
    if not isinstance(data, dict) or "params" not in data or "config" not in data:
        raise CpgbenchError(f"{path} is not a cpg.json (needs 'params' and 'config')")
    file_env = data.get("env", ENV_ID)
    if file_env != ENV_ID or (env_id is not None and env_id != file_env):
        raise CpgbenchError(f"{path} is a CPG for {file_env}, not for {env_id or ENV_ID}")
    cfg_keys = set(CPGConfig.__dataclass_fields__)
    cfg = CPGConfig(**{k: v for k, v in data["config"].items() if k in cfg_keys})
    prov = {k: data[k] for k in ("provenance", "best_fitness", "per_omega_progress") if k in data}
    ctrl = CPGController(data["params"], cfg, name=data.get("name", "cpg"), provenance={"file": path, **prov})
    ctrl.trained_omegas = tuple(data.get("optimize", {}).get("omegas", ()))
    return ctrl
