"""The algorithm registry: its names are the command line's choices, off-policy is read from
the class, and one new entry is all an algorithm needs to be parsed, configured, trained,
checkpointed, resumed and loaded."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from agents.cli.args import build_parser
from agents.errors import UserError
from agents.training import algorithms
from agents.training.algorithms import algo_class, check_algo, is_off_policy, names
from agents.training.config import HYPERPARAMS_DIR, load_run_config, resolve_config
from agents.training.runs import load_policy
from agents.training.trainer import train

SHORT = {"episode_seconds": 0.5}


class RenamedSAC(SAC):
    """A new off-policy algorithm as far as the pipeline can tell: its own class and name."""


class BareOffPolicy(OffPolicyAlgorithm):
    """Derives from OffPolicyAlgorithm directly, as TD3 or DQN do."""

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        raise NotImplementedError


class SacNamedPPO(PPO):
    """On-policy, whatever its name says."""


class BufferAtStart(BaseCallback):
    """Records how full the replay buffer is when ``learn`` starts."""

    def _on_training_start(self) -> None:
        self.size = self.model.replay_buffer.size()

    def _on_step(self) -> bool:
        return True


@pytest.fixture
def register(monkeypatch):
    """Register a class of this module under a new name, as a line in ALGORITHMS would."""

    def add(name: str, cls: type) -> None:
        monkeypatch.setitem(algorithms.ALGORITHMS, name, (__name__, cls.__name__))

    return add


def _algo_actions(parser):
    """Every ``--algo`` option of the parser and its subcommands."""
    found = [a for a in parser._actions if "--algo" in a.option_strings]
    for action in parser._actions:
        for sub in getattr(action, "choices", None) or {}:
            if isinstance(action.choices, dict):
                found += _algo_actions(action.choices[sub])
    return found


def test_the_parser_offers_exactly_the_registered_names():
    actions = _algo_actions(build_parser())
    assert len(actions) >= 3  # train.py itself, train and seeds
    for action in actions:
        assert tuple(action.choices) == names()
        assert f"(default: {algorithms.DEFAULT_ALGO})" in action.help
    assert names() == ("ppo", "sac")
    assert algo_class("ppo") is PPO and algo_class("sac") is SAC


def test_off_policy_is_read_from_the_class_never_the_name(register):
    assert is_off_policy("sac") and is_off_policy(SAC)
    assert not is_off_policy("ppo") and not is_off_policy(PPO)
    register("mine", BareOffPolicy)
    register("sac2", SacNamedPPO)
    assert is_off_policy("mine") and is_off_policy(BareOffPolicy)
    assert not is_off_policy("sac2")


@pytest.mark.parametrize("bad", ["dqn", "SAC", "", None, 3])
def test_an_unknown_name_names_the_parameter_and_the_registered_ones(bad):
    with pytest.raises(UserError, match=r"algo must be one of ppo, sac, got ") as e:
        check_algo(bad)
    assert repr(bad) in str(e.value)
    with pytest.raises(UserError, match="algo must be one of ppo, sac"):
        algo_class(bad)
    with pytest.raises(UserError, match="algo must be one of ppo, sac"):
        resolve_config(bad)


def test_a_close_name_gets_a_suggestion():
    with pytest.raises(UserError, match=r"--algo must be one of ppo, sac, got 'sak' .*'sac'"):
        check_algo("sak", "--algo")


def test_an_entry_that_is_not_an_sb3_algorithm_names_itself(monkeypatch):
    monkeypatch.setitem(algorithms.ALGORITHMS, "dict", ("builtins", "dict"))
    with pytest.raises(TypeError, match="'dict': builtins.dict is not an SB3"):
        algo_class("dict")


def test_a_run_config_of_an_unregistered_algorithm_names_the_file(tmp_path, register):
    register("renamed_sac", RenamedSAC)
    cfg = resolve_config("renamed_sac", timesteps=8, conf=HYPERPARAMS_DIR / "sac.yml")
    (tmp_path / "config.yml").write_text(yaml.safe_dump(cfg))
    assert load_run_config(tmp_path)["algo"] == "renamed_sac"
    del algorithms.ALGORITHMS["renamed_sac"]  # monkeypatch restores the table afterwards
    with pytest.raises(UserError, match=r"config.yml: algo must be one of ppo, sac, got"):
        load_run_config(tmp_path)


def test_the_names_cost_no_learning_library():
    """The parser reads the registry for ``train.py --help``: torch and SB3 stay unloaded."""
    code = (
        "import sys\n"
        "from agents.cli.args import build_parser\n"
        "from agents.training.algorithms import names\n"
        "build_parser().format_help(); names()\n"
        "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_new_algorithm_is_one_entry_end_to_end(tmp_path, register):
    register("renamed_sac", RenamedSAC)  # the one edit: an entry in ALGORITHMS
    assert build_parser().parse_args(["--algo", "renamed_sac"]).algo == "renamed_sac"
    over = {"n_envs": 2, "learning_starts": 50, "buffer_size": 1000, "batch_size": 16,
            "checkpoint_freq": 100, "eval_freq": 0}  # fmt: skip
    conf = HYPERPARAMS_DIR / "sac.yml"  # the new algorithm's recipe
    cfg = resolve_config("renamed_sac", seed=4, timesteps=200, env_kwargs=SHORT, overrides=over,
                         conf=conf)  # fmt: skip
    with pytest.raises(UserError, match="unknown hyperparameter 'n_epochs' for renamed_sac"):
        resolve_config("renamed_sac", overrides={"n_epochs": 3}, conf=conf)  # SAC's keys
    train(cfg, tmp_path, progress_bar=False, tensorboard=False)
    assert load_run_config(tmp_path)["algo"] == "renamed_sac"
    # off-policy, so its checkpoints keep the replay buffer, which resuming loads back
    assert sorted((tmp_path / "checkpoints").glob("model_replay_buffer_*_steps.pkl"))
    cfg["n_timesteps"] = 300
    buffer = BufferAtStart()
    train(cfg, tmp_path, resume=True, progress_bar=False, tensorboard=False, callbacks=[buffer])
    assert buffer.size == 200 // 2  # the checkpoint's transitions, one row per step of 2 cars
    model = load_policy(tmp_path).model
    assert type(model) is RenamedSAC and 300 <= model.num_timesteps < 300 + 2


def test_behaviour_cloning_is_refused_for_an_off_policy_algorithm(tmp_path, register):
    register("renamed_sac", RenamedSAC)
    pretrain = {"samples": 100, "epochs": 1, "critic_warmup": 0}
    for name, conf in (("sac", None), ("renamed_sac", HYPERPARAMS_DIR / "sac.yml")):
        cfg = resolve_config(name, timesteps=8, env_kwargs=SHORT,
                             overrides={"n_envs": 2, "pretrain": pretrain}, conf=conf)  # fmt: skip
        with pytest.raises(UserError, match=f"on-policy algorithms .* not the off-policy {name}"):
            train(cfg, tmp_path / name, progress_bar=False, tensorboard=False)
        assert not (tmp_path / name).exists()
