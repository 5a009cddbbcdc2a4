"""The interface through which the trainer and the PPO update reach an optional extension.

An extension is a term beside the recipe's own.  The trainer calls, and only calls:

- :meth:`Extension.attach` once, on the freshly built agent (before the optimizer, so that Adam covers the modules
  it adds and the checkpoint holds them); :attr:`Extension.module_names` lists those modules, each fitted beside
  PPO with a gradient clip of its own (its loss must not shrink the policy's step through a shared norm);
- :meth:`Extension.bind` once, with the trainer's observation normalizer (the same object for the whole run: a
  resume loads its statistics into it), for an extension that needs the observation's scale;
- :meth:`Extension.reset` at the start of every segment (the run's start and each re-seeding of the envs after a
  checkpoint, where every env begins a new episode), for an extension that keeps a state over an episode;
- :meth:`Extension.reward` at every control step of a rollout where the intrinsic reward is paid: its reward per
  env, added to the intrinsic reward;
- :meth:`Extension.rollout_log` after each rollout: what it logs for it;
- :meth:`Extension.losses` on every PPO minibatch: loss terms added to the minibatch's loss, and what it logs.

:attr:`Extension.columns` names every value its logs may hold (progress.csv columns; NaN where it is off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class Step:
    """One control step of a rollout, as an extension's reward sees it ((N, ...) per env)."""

    omega: torch.Tensor  # (N, 1): the episode's omega
    clock_next: torch.Tensor | None  # (N, d): the clock recipe's c_{t+1}
    next_obs: np.ndarray  # (N, d): the normalized observation the action led to (the final one at an episode end)
    weight: float  # the intrinsic term's ramp weight for this rollout
    done: np.ndarray  # (N,): the episode ended at this step (the next step begins a new one)
    progress: float = 0.0  # the fraction of the run's budget done when this rollout began


class Extension:
    module_names: tuple[str, ...] = ()
    columns: tuple[str, ...] = ()

    def attach(self, agent: torch.nn.Module) -> None:
        """Add this extension's modules to ``agent`` (named :attr:`module_names`)."""

    def bind(self, normalizer) -> None:
        """Keep the trainer's observation normalizer (:class:`learned.normalize.Normalizer`) if this extension needs
        it: its ``obs_rms`` statistics are current whenever :meth:`losses` runs."""

    def reset(self, num_envs: int) -> None:
        """Every one of ``num_envs`` envs begins a new episode (a segment starts)."""

    def reward(self, agent: torch.nn.Module, step: Step) -> np.ndarray:
        """The reward paid per env at ``step`` (added to the intrinsic reward)."""
        return np.zeros(len(step.next_obs))

    def rollout_log(self, n_steps: int) -> dict[str, float]:
        """What the rewards of the rollout just collected (``n_steps`` steps) log; the sums start again."""
        return {}

    def losses(self, agent: torch.nn.Module, mb: dict[str, torch.Tensor]) -> tuple[list[torch.Tensor], dict]:
        """Loss terms on a PPO minibatch ``mb`` (the rollout's flat tensors at the minibatch's indices), and what
        they log (averaged over the update's minibatches)."""
        return [], {}

    def prefixes(self) -> tuple[str, ...]:
        """The parameter-name prefixes of this extension's modules in the agent's state dict."""
        return tuple(f"{n}." for n in self.module_names)
