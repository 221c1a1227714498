"""Seed hygiene by construction: the training, validation, evaluation and final-test road
seeds are disjoint ranges, every block of roads a run touches is checked against its range, and the
check loads no learning library."""

from __future__ import annotations

import re
import subprocess
import sys
import typing

import pytest

from agents import seeds
from agents.errors import UserError


def test_the_ranges_are_disjoint_and_ordered():
    (t0, t1), (v0, v1), (e0, e1), (f0, f1) = (
        seeds.RANGES[k] for k in ("training", "validation", "evaluation", "final_test")
    )
    assert t0 == 0 and t1 == v0 == seeds.VALIDATION_SEED and v1 == e0 == seeds.EVAL_SEED
    assert e1 == f0 == seeds.FINAL_TEST_SEED and f1 is None and t1 == seeds.TRAINING_SEED_LIMIT


@pytest.mark.parametrize(
    ("kind", "first", "count"),
    [
        ("training", 1984, 16),  # cars 1984-1999: the last training block of 16
        ("training", 0, 1),
        ("validation", 2000, 20),
        ("validation", 9980, 20),  # roads 9980-9999
        ("evaluation", 10_000, 20),
        ("evaluation", 18_000, 2_000),  # roads 18000-19999: the last evaluation block
        ("final_test", 20_000, 20),
        ("final_test", 123_456, 1_000),
    ],
)
def test_blocks_inside_their_range_pass(kind, first, count):
    assert seeds.check(kind, first, count) == first


@pytest.mark.parametrize(
    ("kind", "first", "count", "words"),
    [
        ("training", 1985, 16, ["seed", "[0, 1984]", "1985..2000", "training"]),  # car 15: 2000
        ("training", 9990, 16, ["[0, 1984]", "training"]),  # cars 10000-10005 were evaluation
        ("training", -1, 1, ["[0, 1999]"]),
        ("validation", 1999, 4, ["[2000, 9996]", "validation"]),
        ("validation", 9997, 4, ["[2000, 9996]", "9997..10000"]),
        ("validation", 2000, 8001, ["8001 seeds do not fit", "validation"]),
        ("evaluation", 9999, 20, ["[10000, 19980]", "evaluation"]),
        ("evaluation", 19_990, 20, ["[10000, 19980]", "19990..20009"]),  # 20000+: final test
        ("final_test", 19_999, 1, [">= 20000", "final_test"]),
        ("training", 0, 0, ["at least one"]),
        ("training", 1.5, 1, ["integer"]),
    ],
)
def test_blocks_leaving_their_range_are_refused_naming_the_range(kind, first, count, words):
    with pytest.raises(UserError) as e:
        seeds.check(kind, first, count)
    for word in words:
        assert word in str(e.value), (word, str(e.value))


def test_the_error_names_the_parameter():
    with pytest.raises(UserError, match="--n-roads"):
        seeds.check("validation", 2000, 9000, name="--n-roads")


def test_importing_the_seeds_loads_no_learning_library():
    code = (
        "import sys, agents.seeds\n"
        "print(sorted(m for m in ('torch', 'stable_baselines3', 'optuna') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_tuning_trial_seeds_keep_every_car_on_training_roads():
    from agents.training.tuning import trial_seed

    limit = seeds.TRAINING_SEED_LIMIT
    assert [trial_seed(0, k, 16) for k in range(3)] == [0, 1, 2]  # seed + k, as before
    for trial in (0, 1, limit - 16, limit, 10 * limit + 7):
        first = trial_seed(5, trial, 16)
        assert first >= 0 and first + 16 <= limit
    assert trial_seed(1984, 1, 16) == 0  # wraps instead of reaching validation road 2000
    with pytest.raises(UserError, match="training"):
        trial_seed(1990, 0, 16)


def test_training_refuses_a_config_whose_cars_leave_the_training_roads(tmp_path):
    from agents.training.config import resolve_config
    from agents.training.trainer import train

    config = resolve_config("ppo", seed=0, timesteps=64, overrides={"n_envs": 4})
    config["seed"] = 1998  # a hand-made config skips resolve_config's check
    with pytest.raises(UserError, match="training"):
        train(config, tmp_path / "run", progress_bar=False, tensorboard=False)
    assert not (tmp_path / "run").exists()


def test_a_block_as_large_as_its_range_fits_and_the_default_block_is_one_seed():
    """A block that fills its range exactly lies wholly inside it; ``count`` defaults to one
    seed, so the last seed of a range is a valid first seed on its own."""
    assert seeds.check("training", 0, seeds.TRAINING_SEED_LIMIT) == 0
    assert seeds.check("validation", seeds.VALIDATION_SEED, 8_000) == seeds.VALIDATION_SEED
    assert seeds.check("evaluation", seeds.EVAL_SEED, 10_000) == seeds.EVAL_SEED
    assert seeds.check("training", seeds.TRAINING_SEED_LIMIT - 1) == seeds.TRAINING_SEED_LIMIT - 1
    assert seeds.check("validation", seeds.EVAL_SEED - 1) == seeds.EVAL_SEED - 1
    with pytest.raises(UserError, match="9999"):
        seeds.check("validation", seeds.EVAL_SEED - 1, 2)


def _refusal(*args, **kwargs) -> str:
    with pytest.raises(UserError) as e:
        seeds.check(*args, **kwargs)
    return str(e.value)


def _names(message: str, word: str) -> bool:
    """Whether ``word`` stands in ``message`` as a word of its own (not glued to other text)."""
    return re.search(rf"(?<![\w-]){re.escape(word)}(?![\w-])", message) is not None


@pytest.mark.parametrize(
    ("args", "culprit", "facts", "last"),
    [
        (("final", 0), "kind", ["'final'", "evaluation", "final_test"], "got 'final'"),
        (("training", 1.5), "--seed", ["1.5"], "got 1.5"),
        (("training", 0, 2.5), "--seed", ["2.5"], "got 2.5"),
        (("training", 0, 0), "--seed", ["0"], "got 0"),
        (("final_test", 19_999), "--seed", ["20000", "final_test"], "got 19999"),
        (("validation", 2000, 8001), "--seed", ["8001", "[2000, 10000)", "(8000 seeds)"], None),
        (("training", 1985, 16), "--seed", ["[0, 1984]", "16", "1985..2000", "[0, 2000)"],
         "got 1985"),
    ],
)  # fmt: skip
def test_every_refusal_names_its_culprit_and_ends_with_the_value_it_got(args, culprit, facts, last):
    """The message names the culprit and what is accepted, each as a word of its own, and
    (the project's convention for a refused value, ``... got <value>``) ends with the value
    that was refused, so the command line's one-line error reads as a sentence."""
    message = _refusal(*args, name="--seed")
    assert _names(message, culprit), message
    for fact in facts:
        assert _names(message, fact), (fact, message)
    if last is not None:
        assert message.endswith(last), message


def test_the_default_name_of_the_seed_is_seed():
    assert _names(_refusal("training", -1), "seed")
    assert _names(_refusal("training", 1.5), "seed")


def test_the_public_names_exist_and_their_annotations_resolve():
    """Every name in ``__all__`` is defined, and the annotations the API reference renders are
    valid types."""
    assert all(hasattr(seeds, n) for n in seeds.__all__)
    assert typing.get_type_hints(seeds)["RANGES"] == dict[str, tuple[int, int | None]]
    assert typing.get_type_hints(seeds.check)["count"] is int
