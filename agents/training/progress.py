"""One tqdm bar over every phase of a run: :class:`RunProgress` and :class:`ProgressCallback`
(the optional behaviour-cloning warm start and ``model.learn``), whose total is the number of
steps the run will really take (:func:`planned_timesteps`), so a finished run ends at exactly
100 %. SB3's own ``ProgressBarCallback`` covers one ``learn`` call and overshoots its total by
the rest of the last rollout."""

from __future__ import annotations

import math

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFrequencyUnit
from tqdm.auto import tqdm

__all__ = ["ProgressCallback", "RunProgress", "planned_timesteps"]


def planned_timesteps(model, start: int, target: int) -> int:
    """The ``num_timesteps`` at which ``model.learn`` stops when it runs from ``start`` to
    ``target`` steps: SB3 only stops between rollouts (PPO: ``n_steps * n_envs`` steps each;
    SAC with a step-unit ``train_freq``: ``train_freq * n_envs``), so it ends at the first
    multiple of the rollout past ``target``."""
    if target <= start:
        return int(start)
    if isinstance(model, OnPolicyAlgorithm):
        grain = model.n_steps * model.n_envs
    elif model.train_freq.unit == TrainFrequencyUnit.STEP:
        grain = model.train_freq.frequency * model.n_envs
    else:  # episode-unit train_freq: rollouts end with episodes, not on a step grid
        grain = model.n_envs
    return int(start + math.ceil((target - start) / grain) * grain)


class RunProgress:
    """One progress bar over all phases of a run.

    Its unit is a step: one environment transition collected (the teacher's rollouts of the
    behaviour-cloning warm start, the critic warm-up, learning) or one sample fitted once by
    an epoch of behaviour cloning. The description names the phase under way.

    Parameters
    ----------
    total : int
        Steps of the whole run.
    initial : int
        Steps already done (a resumed run starts its bar there).
    """

    def __init__(self, total: int, initial: int = 0, **tqdm_kwargs) -> None:
        if not 0 <= initial <= total:
            raise ValueError(f"initial must be in [0, total={total}], got {initial!r}")
        self.bar = tqdm(
            total=int(total),
            initial=int(initial),
            unit="step",
            unit_scale=True,
            dynamic_ncols=True,
            **tqdm_kwargs,
        )

    def phase(self, name: str) -> None:
        self.bar.set_description(name, refresh=False)

    def advance(self, steps: int) -> None:
        self.bar.update(int(steps))

    def close(self) -> None:
        self.bar.close()


class ProgressCallback(BaseCallback):
    """Advance a :class:`RunProgress` by the environment steps of one ``model.learn`` call."""

    def __init__(self, progress: RunProgress, phase: str) -> None:
        super().__init__(verbose=0)
        self.progress = progress
        self.phase_name = phase

    def _on_training_start(self) -> None:
        self.progress.phase(self.phase_name)
        self._last = self.model.num_timesteps

    def _on_step(self) -> bool:
        n = self.model.num_timesteps
        self.progress.advance(n - self._last)
        self._last = n
        return True
