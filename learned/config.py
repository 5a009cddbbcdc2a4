"""The trainer's one frozen config, with Table 4.1 / 4.2 defaults, written into every checkpoint."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError, check_omega
from cpgbench.oscillator import FORMS, R0

VARIANTS = ("cvae", "vae", "mlp")
RECIPES = ("thesis", "warmup-floor", "clock")
# what the policy is given (the clock recipe): "state" = (s_t, c_{t+1}), Eq. 3.4's pair with the clock's next
# state as s_hat_{t+1}; "phase" = (s_t - c_t, c_{t+1}): the encoded state's deviation from the clock and the
# clock's next state, from which the clock's speed cannot be read (issue 6: one phase-to-action map for all omegas);
# "obs" = (o_t, s_t, c_{t+1}): the normalized observation as well, a sensory-feedback path beside the encoding
# (issue 6: the encoding, pulled onto the clock, carries little of the heading the policy needs to steer);
# "obs-clock" = (o_t, c_{t+1}): the observation and the clock, no encoding — the CVAE's encoding depends on omega,
# so at an untrained omega it is an input the policy never saw (measured: check_runs.py --swap); the
# representation model then shapes the policy through the intrinsic reward only
POLICY_INPUTS = ("state", "phase", "obs", "obs-clock")
DECODE_FORMS = ("penalty", "gain")  # TrainConfig.clock_decode_form
# The scripts' recipes: the config's own (RECIPES) and presets, each a config recipe plus fixed settings.
# "clock-fixed" (issue 6) is the clock recipe as the fixed-25 arm that passed 4 of 6 seeds with checkpoint selection
# ran it (sessions 16-17: 1.5e6 steps with the ramp over 20-60 % of the run, then resumed to 2e6): 2e6 steps with the
# intrinsic term ramped in over 0.3M-0.9M steps (15-45 %), and, for the CVAE, the policy's encoding conditioned on
# the top trained omega (policy_omega_fixed; 25 for {10, 25}); train_learned.py also keeps every third checkpoint
# for scripts/select_checkpoint.py.  A preset's config says its config recipe ("clock"), so `--recipe clock` and
# every checkpoint keep the meaning they had.


@dataclass(frozen=True)
class Preset:
    recipe: str  # the config recipe it runs
    settings: tuple[tuple[str, object], ...]  # config fields it sets
    fixed_top_omega: bool = False  # the CVAE policy's encoding conditioned on the top trained omega
    keep_checkpoints: int = 0  # train_learned.py keeps every Nth checkpoint (--keep-every N * --checkpoint-every)


_CLOCK_FIXED = Preset("clock", (("timesteps", 2_000_000), ("warmup_start", 0.15), ("warmup_end", 0.45)),
                     fixed_top_omega=True, keep_checkpoints=3)
# "clock-decode" (issue 6, session 20) is clock-fixed with the clock-decoding term (TrainConfig.clock_decode) at 1;
# "clock-gain" (session 21) the same with the term in its gain form (TrainConfig.clock_decode_form)
PRESETS = {"clock-fixed": _CLOCK_FIXED,
           "clock-decode": replace(_CLOCK_FIXED, settings=_CLOCK_FIXED.settings + (("clock_decode", 1.0),)),
           "clock-gain": replace(_CLOCK_FIXED, settings=_CLOCK_FIXED.settings + (
               ("clock_decode", 1.0), ("clock_decode_form", "gain")))}
SCRIPT_RECIPES = RECIPES + tuple(PRESETS)
DEFAULT_RECIPE = "clock-fixed"  # the scripts' default: the procedure that walks and modulates (README, issue 6)
# What a non-thesis recipe changes besides its own mechanism: omega read as the cycle's angular frequency
# (the thesis reads Eq. 2.1 so) and beta applied to the normalized intrinsic term.  `thesis` is Table 4.2.
RECIPE_DEFAULTS = {"thesis": {}, "warmup-floor": {"oscillator": "angular", "beta": 1.0},
                   "clock": {"oscillator": "angular", "beta": 1.0}}

# Table 4.2: (timesteps, beta, lambda) per env and representation variant
TABLE_4_2 = {
    ("AntBulletEnv-v0", "cvae"): (3_000_000, 10.0, 0.007),
    ("AntBulletEnv-v0", "vae"): (3_500_000, 7.5, 0.007),
    ("HalfCheetahBulletEnv-v0", "cvae"): (3_000_000, 2.5, 0.004),
    ("HalfCheetahBulletEnv-v0", "vae"): (3_500_000, 2.5, 0.007),
}


@dataclass(frozen=True)
class TrainConfig:
    env_id: str = "AntBulletEnv-v0"
    variant: str = "cvae"
    omegas: tuple[float, ...] = (10.0, 25.0)  # discrete uniform p(omega); empty when omega_range is set
    omega_range: tuple[float, float] | None = None  # continuous uniform p(omega)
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
    # recipes "warmup-floor" (issue 6 prototype) and "clock" (learned/clock.py): the intrinsic term is
    # normalized (by the static floor, or by n_pairs * r0^2) and ramped in from 0 between these fractions of the run
    warmup_start: float = 0.2
    warmup_end: float = 0.6  # warmup_end <= warmup_start: no ramp (full weight from the first update)
    intrinsic_norm: bool = True  # False: the raw -beta * d2 of Eq. 3.5 (ablation of the normalization)
    policy_input: str = "state"  # POLICY_INPUTS; "phase" only with the clock recipe
    # training only (issue 6): the walk target's direction drawn from U(-target_angle, target_angle) rad at each
    # reset, so the policy must steer; 0 = the stock target straight ahead.  Evaluation always uses the stock one.
    target_angle: float = 0.0
    # the policy's initial log action std (state-independent); 0 = std 1 (the thesis does not give it).  Issue 6:
    # with std 1 on actions in [-1, 1] the policy starts mostly noise, and the obs-clock runs that never walked had
    # settled on standing before a gait appeared; the RL Baselines3 Zoo starts its Bullet envs at -2
    init_log_std: float = 0.0
    # decay the learning rate linearly from lr to 0 over the run (CleanRL's PPO default; the thesis gives one
    # constant rate).  Issue 6: obs-clock runs that learned a gait lost it late in the run, at the full clock weight
    anneal_lr: bool = False
    # the clock recipe's lock as a constraint (issue 6): with beta_target > 0, beta is a multiplier adapted after
    # every update once the ramp has ended, log beta += beta_rate * (e / beta_target - 1), e = the rollout's mean
    # tracking error ||mu_{t+1} - c_{t+1}||^2 / (n_pairs r0^2), held in [beta / 4, 4 beta] (PID-Lagrangian-style,
    # Stooke et al. 2020, its integral term).  Why: at a fixed beta the two runs that passed every bar held e at
    # 0.02-0.06 after the ramp (the obs-clock one until 1.13M steps, then up to 0.24 as its walking fell); the
    # annealed-rate runs that walk with one gait ran at 0.07-0.68 (README).  0 = a fixed beta (the thesis)
    beta_target: float = 0.0
    beta_rate: float = 0.05
    # the CVAE policy's encoding conditioned on a jittered omega (issue 6): in training, the s_t the policy is
    # given is q(s | o_t, omega + u), u ~ U(-J, J) drawn once per episode, while the clock, the intrinsic reward,
    # the ELBO and the value keep the episode's omega; evaluation conditions on the episode's omega (u = 0).  Why:
    # with a 2-value p(omega) the encoder is conditioned on 10 and 25 only, so at an untrained omega the policy's
    # s_t is an input it never saw (the CVAE seeds fail between their trained omegas, 2 of 10 untrained cells pass,
    # 8 of 10 trained; the VAE, whose encoder ignores omega, does as well between them as at them).  0 = off
    policy_omega_jitter: float = 0.0
    # the CVAE policy's encoding conditioned on one fixed omega W, in training and evaluation alike (issue 6):
    # the policy is given q(s | o_t, W) at every omega, while the clock, the intrinsic reward, the ELBO (whose
    # rotation the checks measure) and the value keep the episode's omega.  Why: session 5's swap (check_runs.py
    # --swap) evaluated state-input policies at 15 and 20 with their encoder conditioned on 25 instead: 7 of 12
    # cells reached 500 against 3 of 12 as trained; this makes that input the one the policy trains on, so that
    # no omega gives it an encoding it never saw.  0 = off (the encoding at the episode's omega, the thesis)
    policy_omega_fixed: float = 0.0
    # the clock recipe's clock-decoding term (issue 6, session 20): a decoder D(c_t, omega) of the observation from
    # the clock's state alone (the HMM's p(o_t | c_t), beside the thesis's p(o_t | s_t)) is fitted on every rollout,
    # and each step also pays -clock_decode * ramp * min(mean_j (o_{t+1,j} - D(c_{t+1}, omega)_j)^2, DECODE_CLIP)
    # on the normalized observation.  Why: the runs that walk with one gait still meet the tracking term, their
    # omega-conditioned encoder turning at the cycle from a small part of the motion (6-46 % of the action power
    # at the cycle, 62-82 % for the runs that pass: scripts/spectrum.py); the tracking term is met by the encoder,
    # this one only by a motion that is a function of the clock's phase.  0 = off
    clock_decode: float = 0.0
    # the clock-decoding term's form (session 21).  "penalty": -coef * ramp * the clock decoder's capped error, as
    # above.  "gain": +coef * ramp * (e_0 - e_c), where e_c is that capped error and e_0 the capped error of a
    # second decoder D_0(omega) fitted the same way from omega alone (per omega, the observation's mean): the part
    # of the observation's variance that the clock's phase explains beyond omega.  Why: the penalty is met by
    # standing still (a constant observation is decoded exactly): from scratch it stopped the three runs that
    # tried it from walking (seed 15's training progress fell from 452 as its error fell 0.91 -> 0.45); the gain
    # pays nothing for standing still or for a gait the clock does not explain, and pays only for motion that
    # follows the clock's phase
    clock_decode_form: str = "penalty"

    def __post_init__(self):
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
        if self.policy_input not in POLICY_INPUTS:
            raise CpgbenchError(f"unknown policy input {self.policy_input!r}; choose one of {', '.join(POLICY_INPUTS)}")
        if self.policy_input != "state" and (self.recipe != "clock" or self.variant == "mlp"):
            raise CpgbenchError(f"policy input {self.policy_input!r} needs the clock recipe and a representation model")
        if self.omega_range is not None:
            lo, hi = (check_omega(w) for w in self.omega_range)
            if hi <= lo:
                raise CpgbenchError(f"omega range must have low < high, got {self.omega_range}")
        elif not self.omegas:
            raise CpgbenchError("the omega list is empty: give --omegas or --omega-range")
        else:
            [check_omega(w) for w in self.omegas]
        if not (0.0 <= self.warmup_start <= 1.0 and 0.0 <= self.warmup_end <= 1.0):
            raise CpgbenchError(f"warmup fractions must lie in [0, 1], got {self.warmup_start}, {self.warmup_end}")
        if not 0.0 <= self.target_angle <= math.pi:
            raise CpgbenchError(f"target angle must lie in [0, pi] rad, got {self.target_angle}")
        if not (math.isfinite(self.init_log_std) and -5.0 <= self.init_log_std <= 1.0):
            raise CpgbenchError(f"initial log std must lie in [-5, 1], got {self.init_log_std}")
        if not (math.isfinite(self.beta_target) and self.beta_target >= 0.0):
            raise CpgbenchError(f"beta target must be >= 0 (0 = a fixed beta), got {self.beta_target}")
        if self.beta_target > 0 and self.recipe != "clock":
            raise CpgbenchError("an adaptive beta (--beta-target) needs the clock recipe: its error is the clock's")
        if not (math.isfinite(self.beta_rate) and 0.0 < self.beta_rate <= 1.0):
            raise CpgbenchError(f"beta rate must lie in (0, 1], got {self.beta_rate}")
        if not (math.isfinite(self.policy_omega_jitter) and 0.0 <= self.policy_omega_jitter <= 20.0):
            raise CpgbenchError(f"policy omega jitter must lie in [0, 20], got {self.policy_omega_jitter}")
        if self.policy_omega_jitter > 0 and (self.variant != "cvae" or self.recipe != "clock"
                                             or self.policy_input == "obs-clock"):
            raise CpgbenchError("a policy omega jitter needs the CVAE, the clock recipe and an encoding in the "
                                "policy's input (not obs-clock)")
        if not (math.isfinite(self.policy_omega_fixed) and self.policy_omega_fixed >= 0.0):
            raise CpgbenchError(f"fixed policy omega must be > 0 (0 = off), got {self.policy_omega_fixed}")
        if self.policy_omega_fixed > 0:
            check_omega(self.policy_omega_fixed)
            if self.variant != "cvae" or self.recipe != "clock" or self.policy_input == "obs-clock":
                raise CpgbenchError("a fixed policy omega needs the CVAE, the clock recipe and an encoding in the "
                                    "policy's input (not obs-clock)")
            if self.policy_omega_jitter > 0:
                raise CpgbenchError("choose a policy omega jitter or a fixed policy omega, not both")
        if not (math.isfinite(self.clock_decode) and self.clock_decode >= 0.0):
            raise CpgbenchError(f"clock decode coefficient must be >= 0 (0 = off), got {self.clock_decode}")
        if self.clock_decode > 0 and (self.recipe != "clock" or self.variant == "mlp"):
            raise CpgbenchError("a clock-decoding term needs the clock recipe and a representation model")
        if self.clock_decode_form not in DECODE_FORMS:
            raise CpgbenchError(f"unknown clock-decoding form {self.clock_decode_form!r}; choose one of "
                                f"{', '.join(DECODE_FORMS)}")
        if self.clock_decode_form != "penalty" and self.clock_decode <= 0:
            raise CpgbenchError(f"the clock-decoding form {self.clock_decode_form!r} needs the term: give "
                                "--clock-decode COEF > 0")
        if self.clock_decode > 0 and self.beta <= 0:
            raise CpgbenchError("a clock-decoding term is paid beside the intrinsic term: it needs beta > 0")
        if (self.num_envs * self.n_steps) % self.minibatches:
            raise CpgbenchError("num_envs * n_steps must be divisible by minibatches")
        if self.timesteps < self.num_envs * self.n_steps:
            raise CpgbenchError(f"timesteps must be >= one rollout ({self.num_envs * self.n_steps})")

    @property
    def omega_bounds(self) -> tuple[float, float]:
        if self.omega_range is not None:
            return float(self.omega_range[0]), float(self.omega_range[1])
        return float(min(self.omegas)), float(max(self.omegas))

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> TrainConfig:
        d = dict(d)
        d["omegas"] = tuple(d.get("omegas", ()))
        if d.get("omega_range") is not None:
            d["omega_range"] = tuple(d["omega_range"])
        fields = set(TrainConfig.__dataclass_fields__)
        return TrainConfig(**{k: v for k, v in d.items() if k in fields})


def table_defaults(env_id: str, variant: str, recipe: str = "thesis", **overrides) -> TrainConfig:
    """A config with Table 4.2's timesteps, beta and lambda for (env, variant) — MLP uses the CVAE budget —
    then the recipe's own defaults (:data:`RECIPE_DEFAULTS`), a preset's settings (:data:`PRESETS`), then
    ``overrides``; a fixed-omega preset then conditions the CVAE policy's encoding on the top trained omega unless
    ``overrides`` sets ``policy_omega_fixed``.  The recipes shape the
    representation model's terms, so the MLP (plain PPO, none of them) always gets ``recipe="thesis"``."""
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
    if (preset.fixed_top_omega and variant == "cvae" and "policy_omega_fixed" not in overrides
            and cfg.policy_input != "obs-clock"):
        cfg = replace(cfg, policy_omega_fixed=cfg.omega_bounds[1])
    return cfg
