"""The trainer's one frozen config, with Table 4.1 / 4.2 defaults, written into every checkpoint.

A stored config carries its format's ``version``.  :meth:`TrainConfig.from_dict` reads the current version only
and refuses unknown keys; :meth:`TrainConfig.from_stored` (used to load checkpoints) first migrates an older one
(:func:`migrate_config`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError, check_omega
from cpgbench.oscillator import FORMS, R0
from learned.extensions import EXTENSION_CONFIGS, ClockDecodeConfig, MirrorConfig, PhaseLockConfig

CONFIG_VERSION = 2
VARIANTS = ("cvae", "vae", "mlp")
RECIPES = ("thesis", "clock")  # the thesis as printed (Table 4.2); the clock recipe (learned/clock.py)


@dataclass(frozen=True)
class Preset:
    """A script recipe that is a config recipe plus fixed settings: its configs say the config recipe, so that
    ``--recipe clock`` and every checkpoint keep their meaning."""

    recipe: str  # the config recipe it runs
    settings: tuple[tuple[str, object], ...]  # config fields it sets
    fixed_top_omega: bool = False  # the CVAE policy's encoding conditioned on the top trained omega
    keep_checkpoints: int = 0  # train_learned.py keeps every Nth checkpoint (--keep-every N * --checkpoint-every)


# "clock-fixed" (the scripts' default before "clock-gain4"): the clock recipe for 2e6 steps with the intrinsic
# term ramped in over 15-45 % of the run (0.3M-0.9M steps), the CVAE policy's encoding conditioned on the top
# trained omega (policy_omega_fixed), and every third checkpoint kept for scripts/select_checkpoint.py.
# "clock-gain": the same with the clock-decoding term (learned/extensions/clock_decode.py) at coefficient 1.
# "clock-gain4", the scripts' default: clock-gain over the thesis's 4-value p(omega) = {10, 15, 20, 25}, the best
# measured pass rate (docs/recipes.md); the thesis's 2-value setting is `--omegas 10 25` away.
_CLOCK_FIXED = Preset("clock", (("timesteps", 2_000_000), ("warmup_start", 0.15), ("warmup_end", 0.45)),
                      fixed_top_omega=True, keep_checkpoints=3)
_CLOCK_GAIN = replace(_CLOCK_FIXED, settings=_CLOCK_FIXED.settings + (("clock_decode", ClockDecodeConfig(coef=1.0)),))
PRESETS = {"clock-fixed": _CLOCK_FIXED,
           "clock-gain": _CLOCK_GAIN,
           "clock-gain4": replace(_CLOCK_GAIN, settings=_CLOCK_GAIN.settings + (("omegas", (10.0, 15.0, 20.0, 25.0)),))}
SCRIPT_RECIPES = RECIPES + tuple(PRESETS)
DEFAULT_RECIPE = "clock-gain4"  # the scripts' default: the procedure with the best measured pass rate
# What the clock recipe changes besides its own mechanism: omega read as the cycle's angular frequency (the thesis
# reads Eq. 2.1 so) and beta applied to the normalized intrinsic term.  `thesis` is Table 4.2.
RECIPE_DEFAULTS = {"thesis": {}, "clock": {"oscillator": "angular", "beta": 1.0}}

# Table 4.2: (timesteps, beta, lambda) per env and representation variant
TABLE_4_2 = {
    ("AntBulletEnv-v0", "cvae"): (3_000_000, 10.0, 0.007),
    ("AntBulletEnv-v0", "vae"): (3_500_000, 7.5, 0.007),
    ("HalfCheetahBulletEnv-v0", "cvae"): (3_000_000, 2.5, 0.004),
    ("HalfCheetahBulletEnv-v0", "vae"): (3_500_000, 2.5, 0.007),
}


@dataclass(frozen=True)
class TrainConfig:
    version: int = CONFIG_VERSION  # the stored format's version (:func:`migrate_config`)
    env_id: str = "AntBulletEnv-v0"
    variant: str = "cvae"
    omegas: tuple[float, ...] = (10.0, 25.0)  # discrete p(omega), one entry per episode; empty with omega_range
    omega_range: tuple[float, float] | None = None  # continuous uniform p(omega)
    # a curriculum over omega: for the first `first_omegas_until` fraction of the run each episode draws one entry of
    # `first_omegas` uniformly instead of p(omega); each is one of p(omega)'s values (in its range for a continuous
    # p(omega)).  () = off (the default)
    first_omegas: tuple[float, ...] = ()
    first_omegas_until: float = 0.0
    timesteps: int = 3_000_000
    beta: float = 10.0  # intrinsic reward coefficient (Eq. 3.5)
    lam: float = 0.007  # variational loss coefficient (Eq. 3.9)
    sigma_o: float = 0.3  # prior std (Eq. 3.7); the thesis does not give it
    oscillator: str = "thesis"
    r0: float = R0
    recipe: str = "thesis"
    # PPO, Table 4.1
    num_envs: int = 8
    n_steps: int = 512  # per env per rollout: not given by the thesis (SB3's benchmark setting)
    minibatches: int = 32
    epochs: int = 10
    lr: float = 5e-5
    clip: float = 0.2
    gae_lambda: float = 0.95
    gamma: float = 0.99
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    hidden: int = 256
    value_hidden: int = 64
    seed: int = 0
    workers: int = 2  # env worker processes
    checkpoint_every: int = 10  # updates; envs are re-seeded at each checkpoint so --resume is exact
    # the clock recipe: the intrinsic term is normalized (by n_pairs * r0^2) and ramped in from 0 between these
    # fractions of the run; warmup_end <= warmup_start: no ramp (full weight from the first update)
    warmup_start: float = 0.2
    warmup_end: float = 0.6
    # the CVAE policy's encoding conditioned on one fixed omega W, in training and evaluation alike: the policy is
    # given q(s | o_t, W) at every omega, while the clock, the intrinsic reward, the ELBO and the value keep the
    # episode's omega, so that no omega gives the policy an encoding it never saw.  Measured: state-input policies
    # evaluated at the untrained 15 and 20 with their encoder conditioned on 25 reached a return of 500 in 7 of 12
    # cells, against 3 of 12 conditioned as trained (scripts/check_runs.py --swap).  0 = off (the thesis)
    policy_omega_fixed: float = 0.0
    # the clock-decoding term (learned/extensions/clock_decode.py); None = off
    clock_decode: ClockDecodeConfig | None = None
    # the mirror-symmetry term (learned/extensions/mirror.py); None = off
    mirror: MirrorConfig | None = None
    # the phase-lock term (learned/extensions/phase_lock.py); None = off
    phase_lock: PhaseLockConfig | None = None

    def __post_init__(self):
        if self.version != CONFIG_VERSION:
            raise CpgbenchError(f"config version {self.version!r}: this code builds version {CONFIG_VERSION}")
        self._check_names()
        self._check_numbers()
        self._check_omegas()
        if not (0.0 <= self.warmup_start <= 1.0 and 0.0 <= self.warmup_end <= 1.0):
            raise CpgbenchError(f"warmup fractions must lie in [0, 1], got {self.warmup_start}, {self.warmup_end}")
        self._check_policy_omega()
        for name, kind in EXTENSION_CONFIGS.items():
            ext = getattr(self, name)
            if ext is not None:
                if not isinstance(ext, kind):
                    raise CpgbenchError(f"{name} must be a {kind.__name__} or None, got {ext!r}")
                ext.check(self)
        if (self.num_envs * self.n_steps) % self.minibatches:
            raise CpgbenchError("num_envs * n_steps must be divisible by minibatches")
        if self.timesteps < self.num_envs * self.n_steps:
            raise CpgbenchError(f"timesteps must be >= one rollout ({self.num_envs * self.n_steps})")

    def _check_names(self) -> None:
        robot_spec(self.env_id)
        if self.variant not in VARIANTS:
            raise CpgbenchError(f"unknown variant {self.variant!r}; choose one of {', '.join(VARIANTS)}")
        if self.oscillator not in FORMS:
            raise CpgbenchError(f"unknown oscillator form {self.oscillator!r}; choose one of {', '.join(FORMS)}")
        if self.recipe not in RECIPES:
            raise CpgbenchError(f"unknown recipe {self.recipe!r}; choose one of {', '.join(RECIPES)}")
        if self.variant == "mlp" and self.recipe != "thesis":
            raise CpgbenchError(f"recipe {self.recipe!r} needs a representation model; the mlp variant has none "
                                "(its recipe is 'thesis': plain PPO)")

    def _check_numbers(self) -> None:
        """Counts are whole and in range, rates finite and in range: a one-line error before any compute."""
        ints = {"timesteps": 1, "num_envs": 1, "n_steps": 1, "minibatches": 1, "epochs": 1, "hidden": 1,
                "value_hidden": 1, "checkpoint_every": 1, "seed": 0, "workers": 0}
        for name, lo in ints.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise CpgbenchError(f"{name} must be a whole number >= {lo}, got {v!r}")
        positive = ("lr", "clip", "max_grad_norm", "r0", "sigma_o")
        open_unit = {"gamma": (0.0, 1.0), "gae_lambda": (0.0, 1.0)}
        nonneg = ("vf_coef", "ent_coef", "beta", "lam")
        for name in positive + nonneg + tuple(open_unit):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise CpgbenchError(f"{name} must be a finite number, got {v!r}")
        for name in positive:
            if getattr(self, name) <= 0:
                raise CpgbenchError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in nonneg:
            if getattr(self, name) < 0:
                raise CpgbenchError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name, (lo, hi) in open_unit.items():
            if not lo < getattr(self, name) <= hi:
                raise CpgbenchError(f"{name} must lie in ({lo:g}, {hi:g}], got {getattr(self, name)!r}")

    def _check_omegas(self) -> None:
        if self.omega_range is not None:
            lo, hi = (check_omega(w) for w in self.omega_range)
            if hi <= lo:
                raise CpgbenchError(f"omega range must have low < high, got {self.omega_range}")
        elif not self.omegas:
            raise CpgbenchError("the omega list is empty: give --omegas or --omega-range")
        else:
            [check_omega(w) for w in self.omegas]
        self._check_first_omegas()

    def _check_first_omegas(self) -> None:
        """The curriculum: first omegas drawn from p(omega)'s support (a discrete p(omega)'s values, a continuous
        one's range, so that the checks' trained omegas stay p(omega)'s), for a fraction in (0, 1] of the run."""
        until = self.first_omegas_until
        if isinstance(until, bool) or not isinstance(until, (int, float)) or not math.isfinite(until):
            raise CpgbenchError(f"the first omegas' fraction of the run must be a number in (0, 1], got {until!r}")
        if not self.first_omegas and until == 0.0:
            return
        if not self.first_omegas:
            raise CpgbenchError("a first-omegas fraction needs the first omegas (--first-omegas)")
        if not 0.0 < until <= 1.0:
            raise CpgbenchError(f"the first omegas' fraction of the run must lie in (0, 1], got {until!r}")
        for w in self.first_omegas:
            if isinstance(w, bool) or not isinstance(w, (int, float)):
                raise CpgbenchError(f"first omegas must be numbers, got {w!r}")
            check_omega(w)
            if self.omega_range is not None:
                lo, hi = self.omega_bounds
                if not lo <= w <= hi:
                    raise CpgbenchError(f"first omega {w:g} lies outside p(omega)'s range [{lo:g}, {hi:g}]")
            elif w not in self.omegas:
                raise CpgbenchError(f"first omega {w:g} is not one of p(omega)'s values "
                                    f"{{{', '.join(f'{v:g}' for v in self.omegas)}}}")

    def _check_policy_omega(self) -> None:
        if not (math.isfinite(self.policy_omega_fixed) and self.policy_omega_fixed >= 0.0):
            raise CpgbenchError(f"fixed policy omega must be > 0 (0 = off), got {self.policy_omega_fixed}")
        if self.policy_omega_fixed > 0:
            check_omega(self.policy_omega_fixed)
            if self.variant != "cvae" or self.recipe != "clock":
                raise CpgbenchError("a fixed policy omega needs the CVAE and the clock recipe")

    @property
    def omega_bounds(self) -> tuple[float, float]:
        if self.omega_range is not None:
            return float(self.omega_range[0]), float(self.omega_range[1])
        return float(min(self.omegas)), float(max(self.omegas))

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> TrainConfig:
        """A config from :meth:`to_dict`'s dict (the current version; fields it lacks take their defaults);
        one-line errors for unknown keys, another version, or a field of another type than its default's (a
        string for a number, a float for a whole number, a bool, NaN; :mod:`cpgbench.schema`), naming it."""
        from cpgbench.schema import default_of, field, require_like, require_list, require_number, require_object

        require_object(d, "the config")
        names = {f.name for f in fields(TrainConfig)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise CpgbenchError(f"unknown config keys: {', '.join(unknown)}")
        for f in fields(TrainConfig):  # omega_range and the extensions' configs default to None: checked below
            if f.name in d and f.name != "omega_range" and f.name not in EXTENSION_CONFIGS:
                require_like(d[f.name], default_of(f), f.name)
        if d.get("omega_range") is not None:
            for i, w in enumerate(require_list(d["omega_range"], "omega_range", length=2)):
                require_number(w, field("omega_range", i))
        d = dict(d)
        for name in ("omegas", "first_omegas"):
            if name in d:
                d[name] = tuple(d[name])
        if d.get("omega_range") is not None:
            d["omega_range"] = tuple(d["omega_range"])
        for name, kind in EXTENSION_CONFIGS.items():
            if isinstance(d.get(name), dict):
                bad = sorted(set(d[name]) - {f.name for f in fields(kind)})
                if bad:
                    raise CpgbenchError(f"unknown {name} keys: {', '.join(bad)}")
                for f in fields(kind):
                    if f.name in d[name]:
                        require_like(d[name][f.name], default_of(f), field(name, f.name))
                d[name] = kind(**d[name])
        return TrainConfig(**d)

    @staticmethod
    def from_stored(d: dict) -> TrainConfig:
        """A config stored by this or an older version (checkpoints, config.json): :func:`migrate_config`, then
        :meth:`from_dict`."""
        return TrainConfig.from_dict(migrate_config(d))


# ---------------------------------------------------------------------------------------------- migration
# the last commit that runs the options version 2 removed
LEGACY_COMMIT = "75155b6"
# version 1's fields that version 2 removed, each with the value that left it off (its default there)
REMOVED_FIELDS = {"intrinsic_norm": True, "policy_input": "state", "target_angle": 0.0, "init_log_std": 0.0,
                  "anneal_lr": False, "beta_target": 0.0, "beta_rate": 0.05, "policy_omega_jitter": 0.0}


def _removed(what: str) -> CpgbenchError:
    return CpgbenchError(f"{what}: this option was removed in config version {CONFIG_VERSION}; the code that runs "
                         f"it is at commit {LEGACY_COMMIT} (git checkout {LEGACY_COMMIT})")


def migrate_config(d: dict) -> dict:
    """A stored config's dict in the current version's format.  Version 1 (no ``version`` key): a removed field
    that holds its old default is dropped; one that holds another value, the recipe ``warmup-floor`` or the
    clock-decoding term's penalty form is a one-line error naming the commit that still runs it."""
    version = d.get("version", 1)
    if version == CONFIG_VERSION:
        return dict(d)
    if version != 1:
        raise CpgbenchError(f"config version {version!r} is unknown; this code reads versions 1 and {CONFIG_VERSION}")
    d = dict(d)
    for name, off in REMOVED_FIELDS.items():
        value = d.pop(name, off)
        if value != off:
            raise _removed(f"{name}={value!r}")
    if d.get("recipe") == "warmup-floor":
        raise _removed("recipe 'warmup-floor'")
    coef, form = d.pop("clock_decode", 0.0), d.pop("clock_decode_form", "penalty")
    if coef and form != "gain":
        raise _removed(f"the clock-decoding term's {form!r} form (clock_decode={coef:g})")
    d["clock_decode"] = {"coef": float(coef)} if coef else None
    d["version"] = CONFIG_VERSION
    return d


def table_defaults(env_id: str, variant: str, recipe: str = "thesis", **overrides) -> TrainConfig:
    """A config with Table 4.2's timesteps, beta and lambda for (env, variant) — MLP uses the CVAE budget —
    then the recipe's own defaults (:data:`RECIPE_DEFAULTS`), a preset's settings (:data:`PRESETS`), then
    ``overrides``; a fixed-omega preset then conditions the CVAE policy's encoding on the top trained omega unless
    ``overrides`` sets ``policy_omega_fixed``.  The recipes shape the representation model's terms, so the MLP
    (plain PPO, none of them) always gets ``recipe="thesis"``."""
    robot_spec(env_id)
    if recipe not in SCRIPT_RECIPES:
        raise CpgbenchError(f"unknown recipe {recipe!r}; choose one of {', '.join(SCRIPT_RECIPES)}")
    if variant not in VARIANTS:
        raise CpgbenchError(f"unknown variant {variant!r}; choose one of {', '.join(VARIANTS)}")
    steps, beta, lam = TABLE_4_2[(env_id, "cvae" if variant == "mlp" else variant)]
    preset = PRESETS.get(recipe, Preset(recipe, ()))
    if variant == "mlp":
        preset = Preset("thesis", ())
    base = TrainConfig(env_id=env_id, variant=variant, timesteps=steps, beta=beta, lam=lam, recipe=preset.recipe)
    cfg = replace(base, **{**RECIPE_DEFAULTS[preset.recipe], **dict(preset.settings), **overrides})
    if preset.fixed_top_omega and variant == "cvae" and "policy_omega_fixed" not in overrides:
        cfg = replace(cfg, policy_omega_fixed=cfg.omega_bounds[1])
    return cfg
