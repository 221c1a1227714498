"""Reproducibility of ``MRQuarterCar-v0``'s trajectories: bit for bit within one process, and
against stored reference trajectories at a derived tolerance across machines and installs.

**Within one process, bit for bit**: the same seed steps the same trajectories twice, and
``gym.make`` (the scalar env) steps car ``i`` of ``gym.make_vec``'s native vector env (seed
``s + i``), autoresets included, to the last bit.

**Across machines: the stored reference.** ``tests/data/reference_trajectories.npz`` holds
five settings (the Bingham damper by default, with a 15 ms MR lag and with 0.25 s episodes
on a class E road at 30 m/s, i.e. two autoresets each; the Bouc-Wen damper, ``damper=
"bouc_wen"``, by default and with the short episodes), each under three command laws, 120
control periods of three cars: the observation, reward, body acceleration, tire load,
suspension deflection, yield force and MR force of each step (``reference_trajectories.py``,
which also writes it). They are not compared bit for bit: the core's coefficients
(propagators from matrix exponentials, the stationary covariance from Lyapunov solves, the
reward scales) are computed by numpy and scipy through OpenBLAS, which picks its kernels by
CPU at run time, and the kernels round differently. On the AVX-512 AMD EPYC VM the file was
written on (its default kernel is SkylakeX), numpy 2.4.6, scipy 1.17.1, numba 0.68.1, the
largest deviation from the stored file, over the settings of each damper, relative to the
RMS of each stored quantity (``OPENBLAS_CORETYPE=<kernel> python -m
tests.reference_trajectories``; Prescott runs OpenBLAS's Katmai kernels and Zen its Haswell
kernels)::

                 Katmai   Nehalem  Sandybridge Haswell  SkylakeX
    Bingham      4.3e-13  3.7e-13  4.2e-13     6.4e-13  0   (susp_defl; others <= 2.8e-13)
    Bouc-Wen     5.7e-09  9.4e-09  1.0e-08     7.8e-09  0   (reward, body_acc, mr_force)

The compiler does not add to this: on a 2-core AMD EPYC VM without AVX-512, under its
default Haswell kernel, numba 0.59.0 with numpy 1.26.0 and scipy 1.11.1 (the oldest
supported, ``make test-oldest``) and numba 0.68.1 with numpy 2.4.6 and scipy 1.17.1 step
every stored quantity bit for bit alike (``docs/speed.md`` has the table of both ends).

**Tolerance.** Each quantity is compared with ``np.testing.assert_allclose`` at ``atol =
TOL[damper] * rms`` of its stored record (over laws, periods and cars; the observation per
entry), not at a plain ``rtol``: rounding errors are of the size of the quantity's typical
magnitude times the machine epsilon, not of each sample's, and every signal here crosses zero
(velocities, deflections about the static equilibrium, a locked damper's force, the square
wave's zero command), where an ``rtol`` would ask a sample near zero to agree to its own tiny
magnitude (and one that is exactly zero to agree exactly).

* Bingham, ``TOL = 3e-11``. The car is linear and stable between stick/slip events: a
  coefficient a few ULP (eps = 2.2e-16) off moves each substep's state by a few ULP of its
  scale, and those errors add up over the 600 substeps (120 periods of 5), at most about
  600 x 4 eps = 5e-13 of the RMS; the events (located by bisection on the damper's mode)
  pass a state error on through the event instant without amplifying it, as long as no
  bisection decision flips (a flip needs the state within rounding of a chunk boundary; none
  did in these runs). Measured: 6.4e-13 at most; the tolerance is 47 times that.
* Bouc-Wen, ``TOL = 3e-7``. The implicit coupling of car and damper solves each substep's
  damper force until ``|G| <= 1e-9 (|F| + Fy_max + 1 N)``, 1.3e-5 N for the paper's car, so a
  rounding change anywhere moves where the solve stops, by up to that: 1.1e-5 N was measured
  on the MR force, 7.1e-9 of its RMS (1571 N), and the car passes it on (reward 1.0e-8 at
  most). The tolerance is 29 times the largest measured.
* The float32 observation also gets ``rtol = OBS_RTOL`` (2 float32 eps): an entry moves by one
  float32 unit in the last place whenever its float64 value crosses a rounding boundary.

Both tolerances are far below what the physics tests ask of the model (the core against a
10 us solution within 0.3 %, stationary RMS against Lyapunov within 3 %) and far above
rounding. ``test_a_one_in_a_million_change_of_the_body_mass_fails`` shows the check has
teeth: ``m2`` (150 kg) times ``1 + 1e-6`` deviates 1.7e-5 of the RMS on the default setting
(5.7e5 Bingham tolerances) and 3.2e-5 on the Bouc-Wen one (106 Bouc-Wen tolerances).

**When to regenerate** (``python -m tests.reference_trajectories --write``): only with a
change that is meant to move trajectories (the model, its numerics, the road, the reward).
Gymnasium's convention is then a new env id version (``MRQuarterCar-v1``), recorded in
``CHANGELOG.md`` and the ``MRQuarterCarEnv`` docstring, with every table and figure
re-measured. Never to make a new machine or install pass: a failure there is a deviation
rounding does not explain; if a new kernel or compiler is shown to spread further, measure
it as above and widen ``TOL`` with the measurement written here.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import reference_trajectories as ref

import mr_suspension_env
from mr_suspension_env import QuarterCarParams

SETTINGS = ref.settings()


@pytest.fixture(scope="module")
def stored():
    return ref.load()


@pytest.fixture(scope="module")
def stepped():
    return {}


def _run(stepped, name):
    if name not in stepped:
        stepped[name] = ref.run(SETTINGS[name])
    return stepped[name]


def test_the_stored_file_is_small_and_holds_every_setting(stored):
    assert ref.PATH.stat().st_size < 500_000
    assert sorted(stored) == sorted(SETTINGS)
    laws, periods, cars = len(ref.LAWS), ref.PERIODS, len(ref.STORED_CARS)
    for name, record in stored.items():
        assert sorted(record) == sorted(ref.QUANTITIES), name
        assert record["obs"].shape == (laws, periods, cars, len(ref.OBSERVATION_NAMES))
        assert record["obs"].dtype == np.float32
        for q in ref.QUANTITIES[1:]:
            assert record[q].shape == (laws, periods, cars) and record[q].dtype == np.float64


@pytest.mark.parametrize("name", sorted(SETTINGS))
def test_trajectories_match_the_stored_reference(name, stored, stepped):
    actual = _run(stepped, name)
    for q in ref.QUANTITIES:
        ref.assert_close(stored[name][q], actual[q], q, ref.tolerance(name))


@pytest.mark.parametrize("name", ["default", "bouc_wen_short_episodes_class_E_30mps"])
def test_the_same_seed_steps_the_same_trajectories_bit_for_bit(name, stepped):
    first = _run(stepped, name)
    again = ref.run(SETTINGS[name])
    for q in ref.QUANTITIES:
        assert np.array_equal(first[q], again[q]), q


@pytest.mark.parametrize(
    "name", ["default", "short_episodes_class_E_30mps", "bouc_wen_short_episodes_class_E_30mps"]
)
def test_the_scalar_env_steps_each_car_of_the_vector_env_bit_for_bit(name):
    kwargs, n = SETTINGS[name], 3
    vec = gym.make_vec(
        mr_suspension_env.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs
    )
    scalars = [gym.make(mr_suspension_env.ENV_ID, **kwargs) for _ in range(n)]
    fmax = float(vec.single_action_space.high[0])
    restarts = 0
    for law in ref.LAWS:
        obs, _ = vec.reset(seed=ref.SEED)
        for i, env in enumerate(scalars):
            assert np.array_equal(env.reset(seed=ref.SEED + i)[0], obs[i])
        rng = np.random.default_rng(5)
        restarting = [False] * n
        for t in range(ref.PERIODS):
            command = ref._command(law, t, obs, rng, fmax).astype(np.float32)
            obs, reward, terminated, truncated, info = vec.step(command)
            for i, env in enumerate(scalars):
                if restarting[i]:  # Gymnasium's next-step autoreset: this step resets car i
                    restarts += 1
                    restarting[i] = False
                    assert np.array_equal(env.reset()[0], obs[i]) and reward[i] == 0.0
                    continue
                o, r, te, tr, inf = env.step(command[i : i + 1])
                assert np.array_equal(o, obs[i]), (law, t, i)
                assert r == reward[i] and (te, tr) == (terminated[i], truncated[i])
                for q in ref.INFO_ROWS:
                    assert inf[q] == info[q][i], (law, t, i, q)
                restarting[i] = te or tr
    vec.close()
    # 0.25 s episodes: two autoresets per car and law in 120 periods
    assert restarts == (2 * n * len(ref.LAWS) if "short" in name else 0)


@pytest.mark.parametrize("name", ["default", "bouc_wen"])
def test_a_one_in_a_million_change_of_the_body_mass_fails(name, stored):
    kwargs = dict(SETTINGS[name])
    p = kwargs.get("params", QuarterCarParams())
    kwargs["params"] = dataclasses.replace(p, m2=p.m2 * (1 + 1e-6))
    perturbed = ref.run(kwargs)
    tol = ref.tolerance(name)
    worst = max(
        float(np.max(ref.deviation(stored[name][q], perturbed[q])[1])) for q in ref.QUANTITIES
    )
    assert worst > 10 * tol, (worst, tol)  # measured: 1.7e-5 (default), 3.2e-5 (bouc_wen)
    for q in ("reward", "body_acc", "mr_force"):
        with pytest.raises(AssertionError):
            ref.assert_close(stored[name][q], perturbed[q], q, tol)
