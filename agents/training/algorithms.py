"""The algorithm registry: every Stable-Baselines3 algorithm ``train.py`` runs, under the name
that ``--algo``, ``hyperparams/<name>.yml`` and a run's ``config.yml`` use.

Adding an algorithm is one entry in :data:`ALGORITHMS` (and its ``hyperparams/<name>.yml``, or
a ``--conf-file``): the command line's ``--algo`` choices, the config checks, the trainer and
the run loader all read this table, and whatever depends on the kind of algorithm (the replay
buffer in checkpoints, behaviour cloning) asks :func:`is_off_policy`, which looks at the class,
never at the name.

An entry names its class as ``(module, class name)`` and is imported on lookup only: the
command line builds its parser (``train.py --help``, every user mistake caught before
training) from :func:`names` without loading torch and SB3, which would more than double its
start-up time.
"""

from __future__ import annotations

import difflib
import importlib
from typing import Any

from agents.errors import UserError

__all__ = ["ALGORITHMS", "DEFAULT_ALGO", "algo_class", "check_algo", "is_off_policy", "names"]

# name -> (module, class name) of an SB3 algorithm (a subclass of BaseAlgorithm)
ALGORITHMS: dict[str, tuple[str, str]] = {
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
}
# what train.py and resolve_config run when no algorithm is named
DEFAULT_ALGO = "ppo"


def names() -> tuple[str, ...]:
    """The registered names, in the table's order (the parser's ``--algo`` choices)."""
    return tuple(ALGORITHMS)


def check_algo(name: Any, parameter: str = "algo") -> str:
    """``name`` if it is registered, else :class:`UserError` naming ``parameter`` and the
    registered names."""
    if isinstance(name, str) and name in ALGORITHMS:
        return name
    close = difflib.get_close_matches(name, names(), n=1) if isinstance(name, str) else []
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise UserError(f"{parameter} must be one of {', '.join(names())}, got {name!r}{hint}")


def algo_class(name: str, parameter: str = "algo") -> type:
    """The SB3 algorithm class registered as ``name`` (imported now); :class:`UserError` as
    :func:`check_algo` for a name that is not registered, :class:`TypeError` for an entry that
    is not an SB3 algorithm."""
    from stable_baselines3.common.base_class import BaseAlgorithm

    module, attr = ALGORITHMS[check_algo(name, parameter)]
    cls = getattr(importlib.import_module(module), attr)
    # a wrong entry fails here, naming itself, rather than deep inside SB3 at training time
    if not (isinstance(cls, type) and issubclass(cls, BaseAlgorithm)):
        raise TypeError(f"algorithm {name!r}: {module}.{attr} is not an SB3 BaseAlgorithm")
    return cls


def is_off_policy(algo: Any) -> bool:
    """Whether ``algo`` (a registered name, an algorithm class or a model) learns off-policy
    from a replay buffer (SAC, TD3, DQN, ...): its class derives from SB3's
    ``OffPolicyAlgorithm``. Its checkpoints then carry the buffer, which a resumed run needs."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    if isinstance(algo, str):
        cls = algo_class(algo)
    else:
        cls = algo if isinstance(algo, type) else type(algo)
    return issubclass(cls, OffPolicyAlgorithm)
