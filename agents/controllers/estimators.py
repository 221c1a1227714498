"""State estimators for the sensor observation, and :class:`Estimated`, which turns any
full-state controller into one a control unit can run.

``observation="sensors"`` (:mod:`mr_suspension_env.sensors`) gives a controller four numbers per
control period: the body and wheel accelerometers, the ride-height (suspension deflection)
sensor, each delayed, noisy and offset, and the command it sent itself. An estimator turns that
stream into the full-state observation (:data:`mr_suspension_env.env.OBSERVATION_NAMES`), so
that every controller of :mod:`agents.controllers.baselines` and every full-state policy runs
unchanged:

- :class:`KalmanEstimator`: a Kalman filter of the nominal car
  (:func:`mr_suspension_env.linalg.relative_state_space`,
  paper eq. 6) and the road's own stochastic model (paper eq. 1), with the sensor offsets as
  states and the accelerometers as its inputs, the delay compensated by prediction with the
  MR force modelled from the command it knows.
- :class:`IntegratingEstimator`: what production units often do instead, sky-hook on the
  band-limited integral of the body acceleration, with the relative velocity from the
  differentiated, low-passed ride height. It estimates only ``body_vel`` and ``susp_vel``
  (the other entries are NaN).

An estimator's memory is one float64 array per car, shape ``(N, estimator.memory_size)``;
:class:`Estimated` keeps it in SB3's recurrent ``state`` so it works behind ``predict`` in
:func:`agents.evaluation.episodes.evaluate` and everywhere a policy goes.

Invalid readings (NaN, outside the sensor's range, or frozen: an accelerometer's reading
three times the same off its rails, ``freeze_samples`` identical ride heights in a row,
:func:`agents.controllers.detection.repeat_validity`) never enter an estimate: that channel's
innovation is zero (the filter predicts through), and :class:`Estimated` commands its
``fallback_force`` (default 0 N: the damper's off state, the passive car, which is also what
an MR damper does when its current is cut) until every reading is valid again. With
``Estimated(..., detector=FaultDetector())`` stuck readings, offset steps and ramps are
caught too (:mod:`agents.controllers.detection`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg
import scipy.special

from agents.controllers.baselines import Skyhook, float32_cap
from agents.controllers.detection import FaultDetector, repeat_validity
from agents.controllers.integrating import IntegratingEstimator
from mr_suspension_env.layout import OBS, RELATIVE, observation_of_relative
from mr_suspension_env.linalg import (
    held_input_discretisation,
    relative_state_space,
    sampled_with_means,
    stationary_covariance,
)
from mr_suspension_env.params import QuarterCarParams, RoadParams
from mr_suspension_env.sensors import OBSERVATION_NAMES as SENSOR_NAMES
from mr_suspension_env.sensors import Sensors
from mr_suspension_env.validation import real

__all__ = [
    "Estimated",
    "FaultDetector",
    "IntegratingEstimator",
    "KalmanEstimator",
    "integrated_skyhook",
]

N_OBS = OBS.size
N_SENSED = len(SENSOR_NAMES)  # body_acc, wheel_acc, susp_defl, last_command
_Z = RELATIVE.size  # z = [x1', x2', x3', x2 - x1, x3 - x1, x1 - y]
_Y = 6  # road elevation y
_BIAS = slice(7, 10)  # the three sensor offsets
_NX = 10


class KalmanEstimator:
    """Kalman filter of the nominal car, the road and the sensor offsets, with the
    accelerometers as the filter's inputs.

    The MR force is what no model of the damper knows well (it sticks, it switches sign
    within a period, it lags), so the filter does not model it: the two accelerometers drive
    the velocities directly, and the model supplies everything that does not involve the
    damper. State ``s = [z, y, b]`` (10): ``z = [x1', x2', x3', x2 - x1, x3 - x1, x1 - y]``
    of :func:`mr_suspension_env.linalg.relative_state_space` (paper eq. 6 in translation-invariant
    coordinates), the road elevation ``y`` with its own model ``y' = -a y + sigma w``
    (paper eq. 1; ``a``, ``sigma`` of ``road``) and the offsets ``b`` of the three sensors
    (slow random walks; the ride height's is a constant, as nothing tells it from the
    deflection). Dynamics: ``x1'' = a_wheel - b1``, ``x2'' = a_body - b0`` (the readings are
    the period's mean accelerations, so holding them over the period gives the velocities
    exactly; their noise is process noise), ``x3''`` the motor's row of ``relative_state_space`` (it
    does not involve the damper), the deflections their velocities' differences,
    ``(x1 - y)' = x1' + a y - sigma w``. Measurements: the ride height ``x2 - x1 + b2`` at
    ``t_k``, and the car's momentum balance ``m1 x1'' + m2 x2'' + m3 x3'' = -k1 (x1 - y)``
    (the damper's and the springs' forces are internal; the rows of ``relative_state_space``
    weighted by the masses) over the period: the readings are period means, so it measures the
    period's mean state, which the filter carries as the second half of its state ``[s_k, mean_k]``
    (the road moves within a period by as much as the tire's deflection is known, so the mean
    and the end differ). ``R`` is :meth:`mr_suspension_env.sensors.Sensors.measurement_variance`.
    Sampled at ``control_dt``: the transition exactly (``scipy.linalg.expm``), the period
    means and the joint noise covariance by quadrature
    (:func:`mr_suspension_env.linalg.sampled_with_means`).
    ``posterior_variance[k]`` is the filter's own variance of each state after reading ``k``
    of an episode (what its errors are tested against).

    Gains: from the covariance at a reset (the stationary covariance of the passive car on
    ``road``, offsets uniform within their bounds) the Riccati recursion runs until it meets
    its steady state (``scipy.linalg.solve_discrete_are``, or until the gains stop changing
    where the ride height's constant offset makes that fail), and the gain schedule is
    stored: every car uses the gain of its step since reset. A reading at its sensor's rail
    (clipped, not faulty) is replaced by what the model says it reads.

    Readings ``delay`` periods old are filtered at their own instant, and the estimate is
    predicted to now with the full model of ``relative_state_space`` and the commands sent since,
    the MR force modelled as ``Fy sgn(x2' - x1')`` (paper eq. 2) with the yield force through the
    damper's lag (``params.mr_time_constant``) and the sign taken in expectation over the
    filter's own uncertainty of ``x2' - x1'``. The ``mr_force`` entry is the force that the
    body's equation of motion needs for the estimated acceleration.

    Parameters
    ----------
    params : QuarterCarParams
        The nominal car the filter models (default: the paper's).
    road : RoadParams
        The road model (default: class C at 20 m/s, the standard benchmark).
    sensors : Sensors or mapping
        The sensor set the readings come from (default: :class:`Sensors`'s defaults).
    control_dt : float
        The control period, s (default 0.005, the env's).
    offset_walk : float
        How far each offset may drift in 1 s, as a share of its bound, in (0, 10].
        Default 0.01 (chosen on validation roads, ``docs/sensors.md``).
    """

    def __init__(
        self,
        params: QuarterCarParams | None = None,
        road: RoadParams | None = None,
        sensors: Sensors | Mapping[str, Any] | None = None,
        control_dt: float = 0.005,
        offset_walk: float = 0.01,
    ) -> None:
        self.params = QuarterCarParams() if params is None else params
        self.road = RoadParams() if road is None else road
        self.sensors = Sensors.coerce(sensors)
        self.control_dt = real("control_dt", control_dt, low=0.0, high=1.0, low_open=True)
        self.offset_walk = real("offset_walk", offset_walk, low=0.0, high=10.0, low_open=True)
        self.delay = self.sensors.delay_periods(self.control_dt)
        self.ranges = self.sensors.ranges()
        self._build()

    # -- the model -----------------------------------------------------------------------
    def _build(self) -> None:
        p, dt = self.params, self.control_dt
        A, B, G, C_acc, D_acc = relative_state_space(p)
        self.A, self.B = A, B
        a, sigma = self.road.decay_rate, self.road.diffusion
        masses = np.array([p.m1, p.m2, p.m3])
        # the full model [z, y] for the prediction over the delay (force held per period)
        Am = np.zeros((7, 7))
        Am[:_Z, :_Z], Am[:_Z, _Y], Am[_Y, _Y] = A, -a * G, -a
        Bm = np.zeros(7)
        Bm[:_Z] = B
        self.Phi_model, Gamma = held_input_discretisation(Am, Bm, dt)
        self.Gamma_model = Gamma[:, 0]
        # the filter: accelerometers in, kinematics and the motor's row of the model
        Ac = np.zeros((_NX, _NX))
        Bc = np.zeros((_NX, 2))  # inputs [body, wheel] readings
        Bc[1, 0] = Bc[0, 1] = 1.0
        Ac[1, _BIAS.start], Ac[0, _BIAS.start + 1] = -1.0, -1.0
        Ac[2, :_Z] = A[2]
        Ac[3, [1, 0]] = 1.0, -1.0
        Ac[4, [2, 0]] = 1.0, -1.0
        Ac[5, 0], Ac[5, _Y] = 1.0, a
        Ac[_Y, _Y] = -a
        noise = self.sensors.noise_std()
        bound = np.maximum(self.sensors.offset_bound(), 1e-4 * self.ranges)
        road_in = np.zeros(_NX)
        road_in[5], road_in[_Y] = -sigma, sigma
        LQL = np.outer(road_in, road_in)
        # a reading's sample noise, integrated over a period, as white noise of that variance
        floor = 1e-4 * self.ranges[:2]
        LQL[1, 1] += (noise[0] ** 2 + floor[0] ** 2) * dt
        LQL[0, 0] += (noise[1] ** 2 + floor[1] ** 2) * dt
        # the ride height's offset cannot be told from the deflection (the filter's model
        # of the deflection is its rate, the accelerometers' difference): a constant, it is
        # the prior's uncertainty, and only the accelerometers' offsets drift
        LQL[_BIAS, _BIAS] += np.diag((self.offset_walk * bound * [1.0, 1.0, 0.0]) ** 2)
        # The readings are the period's mean accelerations: held over the period they give
        # the velocities exactly (zero-order hold), and the momentum balance of their means
        # measures the period's mean state m_k. The filter's state is [s_k, m_k]:
        #   s_k = Phi s_{k-1} + Gamma u + w,   m_k = Psi s_{k-1} + Lam u + v,
        # (w, v) jointly Gaussian (the road moves within the period: v is not small).
        Phi, Gamma, Psi, Lam, Qj = sampled_with_means(Ac, Bc, LQL, dt)
        n = _NX
        self.Phi = np.zeros((2 * n, 2 * n))
        self.Phi[:n, :n], self.Phi[n:, :n] = Phi, Psi
        self.Gamma = np.vstack([Gamma, Lam])
        Qd = Qj
        # measurements: the ride height at t_k, and m2 a_body + m1 a_wheel = the masses'
        # rows of relative_state_space (less the motor's, which no sensor reads) at m_k, plus
        # offsets
        momentum = masses @ A[:3]  # = -k1 e5 in z coordinates
        H = np.zeros((2, 2 * n))
        H[0, 3], H[0, _BIAS.start + 2] = 1.0, 1.0
        H[1, n : n + _Z] = momentum - p.m3 * A[2]
        H[1, n + _BIAS.start], H[1, n + _BIAS.start + 1] = p.m2, p.m1
        self.H = H
        self.momentum_weights = np.array([p.m2, p.m1])
        var = self.sensors.measurement_variance()
        self.R = np.diag(
            [
                var[2] + (1e-4 * self.ranges[2]) ** 2,
                p.m2**2 * (var[0] + floor[0] ** 2) + p.m1**2 * (var[1] + floor[1] ** 2),
            ]
        )
        # at a reset the readings are of the instant (no period before): m_0 = s_0
        P0 = np.zeros((n, n))
        P0[:7, :7] = _passive_covariance(Am, G, sigma)
        P0[_BIAS, _BIAS] = np.diag(bound**2 / 3.0)
        self.P0 = np.block([[P0, P0], [P0, P0]])
        try:
            P_inf = scipy.linalg.solve_discrete_are(self.Phi.T, H.T, Qd, self.R)
        except (np.linalg.LinAlgError, ValueError):
            # the ride height's constant offset is a mode on the unit circle without noise:
            # then the recursion from P0 is the schedule and its last gain the limit
            P_inf = None
        self.Qd = Qd
        self.gains, self.vrel_std, self.P_inf = self._schedule(self.P0, P_inf, Qd)
        tau = p.mr_time_constant
        self.lag = 0.0 if tau == 0.0 else math.exp(-dt / tau)
        # the mean over a period of the lagged yield force is cmd + (fy0 - cmd) * lag_mean
        self.lag_mean = 0.0 if tau == 0.0 else tau / dt * (1.0 - self.lag)

    def _schedule(self, P0, P_inf, Qd, max_steps: int = 4000):
        """The gains from the reset covariance ``P0`` (the prior of the first reading) until
        they meet the steady state ``P_inf`` (the prior's; None: ``max_steps`` periods).
        Returns the gains, the posterior covariance's diagonal and its std of ``x2' - x1'``
        at each, and the limit prior covariance."""
        H, R = self.H, self.R
        eye = np.eye(len(P0))
        vrel = np.zeros(len(P0))
        vrel[1], vrel[0] = 1.0, -1.0

        def gain(P):
            return np.linalg.solve(H @ P @ H.T + R, H @ P).T

        K_inf = None if P_inf is None else gain(P_inf)
        gains, posts, innov = [], [], []
        P = P0
        for _ in range(max_steps):
            K = gain(P)
            gains.append(K)
            posts.append((eye - K @ H) @ P)
            innov.append(np.diag(H @ P @ H.T + R))
            if K_inf is not None and np.allclose(K, K_inf, rtol=1e-4, atol=1e-9):
                break
            if (
                K_inf is None
                and len(gains) > 1
                and np.allclose(K, gains[-2], rtol=1e-7, atol=1e-12)
            ):
                break
            P = self.Phi @ posts[-1] @ self.Phi.T + Qd
        if K_inf is None:
            P_inf = P
        else:
            gains.append(K_inf)
            posts.append((eye - K_inf @ H) @ P_inf)
            innov.append(np.diag(H @ P_inf @ H.T + R))
        posts = np.array(posts)
        self.innovation_std = np.sqrt(np.array(innov))  # (step, 2): what a test normalises by
        self.posterior_variance = np.einsum("kii->ki", posts)
        vrel_var = np.einsum("i,kij,j->k", vrel, posts, vrel)
        return np.array(gains), np.sqrt(np.maximum(vrel_var, 0.0)), P_inf

    # -- memory: [s (10), fy, the commands of the last delay + 1 periods, the step count,
    #             frozen counts (3), last readings (3)]
    # the filter's state [s_k, mean_k]
    n_states = 2 * _NX

    @property
    def memory_size(self) -> int:
        return 2 * _NX + 1 + (self.delay + 1) + 1 + 3 + 3

    def initial(self, n: int) -> np.ndarray:
        """Memory of ``n`` cars at the start of an episode."""
        mem = np.zeros((int(n), self.memory_size))
        mem[:, -3:] = np.nan  # no last reading yet
        return mem

    def _split(self, mem: np.ndarray):
        d = self.delay
        i = 2 * _NX
        s, fy = mem[:, :i], mem[:, i]
        cmds = mem[:, i + 1 : i + 2 + d]
        i += 2 + d
        count = mem[:, i]
        frozen, last = mem[:, i + 1 : i + 4], mem[:, i + 4 :]
        return s, fy, cmds, count, frozen, last

    def _force(self, z: np.ndarray, fy: np.ndarray, std: float) -> np.ndarray:
        v = z[:, 1] - z[:, 0]
        return fy * scipy.special.erf(v / (math.sqrt(2.0) * max(std, 1e-9)))

    def _lagged(self, fy: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The yield force over a period of command ``cmd`` from ``fy``: (mean, end)."""
        return cmd + (fy - cmd) * self.lag_mean, cmd + (fy - cmd) * self.lag

    def validity(self, readings: np.ndarray, frozen: np.ndarray, last: np.ndarray, freeze: int):
        """:func:`agents.controllers.detection.repeat_validity` with these sensors' ranges."""
        return repeat_validity(readings, frozen, last, self.ranges, freeze)

    def step(
        self,
        mem: np.ndarray,
        sensed: np.ndarray,
        freeze_samples: int = 20,
        invalid: np.ndarray | None = None,
        innovations: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control period for a batch: memory ``(N, memory_size)`` (updated in place) and
        the sensor observation ``(N, 4)``. Returns ``(estimate, valid)``: the full-state
        observation ``(N, 9)`` now, and which readings ``(N, 3)`` were valid. ``invalid``
        (N, 3): readings a detector rejects besides; ``innovations`` (N, 2), if given, gets the
        normalised innovations (ride height, momentum balance; 0 where not used)."""
        s, fy, cmds, count, frozen, last = self._split(mem)
        readings = sensed[:, :3]
        valid, frozen[:] = self.validity(readings, frozen, last, freeze_samples)
        if invalid is not None:
            valid &= ~invalid
        last[:] = readings
        cmds[:, :-1] = cmds[:, 1:].copy()  # cmds[:, 0]: the period the readings end
        cmds[:, -1] = sensed[:, 3]
        k = np.minimum(count.astype(np.int64), len(self.gains) - 1)
        started = count > 0
        std = float(self.vrel_std[-1])
        # the yield force at the readings' instant
        fy_now = np.where(started, self._lagged(fy, cmds[:, 0])[1], 0.0)
        # inputs: the accelerometers, or where one is invalid what the model says it reads
        z = s[:, :_Z]
        force = self._force(z, fy_now, std)
        model_acc = z @ self.A[[1, 0]].T + force[:, None] * self.B[[1, 0]]
        # a reading at its rail is healthy but clipped: used like an invalid one
        usable = valid & (np.abs(np.nan_to_num(readings)) < self.ranges)
        a_new = np.where(usable[:, :2], readings[:, :2], model_acc + s[:, _BIAS][:, :2])
        prior = np.where(started[:, None], s @ self.Phi.T + a_new @ self.Gamma.T, s)
        measured = np.stack([readings[:, 2], a_new @ self.momentum_weights], axis=1)
        innovation = measured - prior @ self.H.T
        innovation[:, 0] = np.where(usable[:, 2], innovation[:, 0], 0.0)
        innovation[:, 1] = np.where(usable[:, :2].all(axis=1), innovation[:, 1], 0.0)
        if innovations is not None:
            innovations[:] = innovation / self.innovation_std[k]
        post = prior + np.einsum("nij,nj->ni", self.gains[k], innovation)
        s[:] = post
        fy[:] = fy_now
        count += 1
        body_acc = a_new[:, 0] - post[:, _BIAS.start]
        # predict to now with the model and the commands sent since
        x, f = post[:, :7], fy_now
        for j in range(1, self.delay + 1):
            mean_f, f = self._lagged(f, cmds[:, j])
            u = self._force(x, mean_f, std)
            x = x @ self.Phi_model.T + u[:, None] * self.Gamma_model
            body_acc = x[:, :_Z] @ self.A[1] + self.B[1] * self._force(x, f, std)
        return self._observation(x, body_acc), valid

    def _observation(self, x: np.ndarray, body_acc: np.ndarray) -> np.ndarray:
        obs = np.empty((len(x), N_OBS))
        # the damper's force from the body's row of the model: x2'' = A[1] z + B[1] F
        mr_force = (body_acc - x[:, :_Z] @ self.A[1]) / self.B[1]
        for i, column in observation_of_relative(x[:, :_Z], body_acc, mr_force).items():
            obs[:, i] = column
        return obs

    def __repr__(self) -> str:
        return f"KalmanEstimator(offset_walk={self.offset_walk:g}, delay={self.delay})"


def _passive_covariance(Am: np.ndarray, G: np.ndarray, sigma: float) -> np.ndarray:
    """Stationary covariance of ``[z, y]`` for the passive car on the road (Lyapunov)."""
    noise = np.zeros(7)
    noise[:_Z], noise[_Y] = G * sigma, sigma
    return stationary_covariance(Am, noise)


class Estimated:
    """A full-state controller behind an estimator: a sensor controller with SB3's
    ``predict``.

    ``Estimated(Skyhook(2000))`` runs sky-hook on the Kalman filter's estimate;
    ``Estimated(load_pretrained())`` the shipped generalist. Observations are the sensor
    observation (``(4,)`` or ``(N, 4)``, :data:`mr_suspension_env.sensors.OBSERVATION_NAMES`);
    the estimator's memory travels in ``state`` (a new episode where ``episode_start``, or
    when ``state`` is None). ``.env_kwargs`` holds the env settings it needs
    (``observation="sensors"`` and its sensors, and the inner controller's own).

    While any reading is invalid (NaN, out of range, or frozen: an accelerometer reading
    three times the same, or ``freeze_samples`` identical ride heights; with a ``detector``
    also stuck, or while its innovation tests are in alarm) the command is
    ``fallback_force`` (N, default 0: the damper's off state); it recovers with the first
    period of valid readings. The command is always finite and in ``[0, Fy_max]``. The
    observation may carry the reception flags of ``Sensors(flag_invalid=True)`` (``(7,)``
    or ``(N, 7)``): a reading flagged 0 is taken as missing.

    Parameters
    ----------
    controller
        Anything with ``predict`` on full-state observations ``(N, 9)``.
    estimator : KalmanEstimator or IntegratingEstimator
        Default: ``KalmanEstimator(sensors=sensors)``.
    sensors : Sensors or mapping
        The sensor set of the env (default: the defaults); the estimator's when it is given.
    fallback_force : float
        N, in [0, Fy_max].
    freeze_samples : int
        Identical ride-height readings in a row taken as a frozen sensor, in [2, 10000].
        Default 20 (0.1 s; its 0.1 mm steps repeat for a few periods at most on a rough
        road). A noisy accelerometer's reading does not repeat: three identical ones in a
        row (off its rails) mark it frozen.
    detector : FaultDetector or None
        Default None (the repeat test alone, as shipped). A
        :class:`agents.controllers.detection.FaultDetector` adds the stuck and innovation
        tests; its memory travels in ``state`` after the estimator's.
    """

    def __init__(
        self,
        controller,
        estimator: KalmanEstimator | IntegratingEstimator | None = None,
        sensors: Sensors | Mapping[str, Any] | None = None,
        fallback_force: float = 0.0,
        freeze_samples: int = 20,
        detector: FaultDetector | None = None,
    ) -> None:
        if estimator is None:
            params = getattr(controller, "params", None)
            estimator = KalmanEstimator(params=params, sensors=sensors)
        self.controller = controller
        self.estimator = estimator
        params = getattr(controller, "params", None) or QuarterCarParams()
        self.max_yield_force = params.max_yield_force
        self._cap = float(float32_cap(self.max_yield_force))
        self.fallback_force = real(
            "fallback_force", fallback_force, low=0.0, high=self.max_yield_force
        )
        if int(freeze_samples) != freeze_samples or not 2 <= freeze_samples <= 10_000:
            raise ValueError(
                f"freeze_samples must be an integer in [2, 10000], got {freeze_samples!r}"
            )
        self.freeze_samples = int(freeze_samples)
        if detector is not None and not isinstance(detector, FaultDetector):
            raise TypeError(f"detector must be a FaultDetector or None, got {detector!r}")
        self.detector = detector
        self.memory_size = estimator.memory_size + (0 if detector is None else detector.memory_size)
        inner = dict(getattr(controller, "env_kwargs", None) or {})
        self.env_kwargs = {
            **inner,
            "observation": "sensors",
            "sensors": estimator.sensors.as_dict(),
            "control_dt": estimator.control_dt,
        }

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (1, 2) or obs.shape[-1] not in (N_SENSED, N_SENSED + 3):
            raise ValueError(
                f"observation must be the sensor observation, shape ({N_SENSED},) or "
                f"(N, {N_SENSED}) (or {N_SENSED + 3} with reception flags), got {obs.shape}"
            )
        batch = np.atleast_2d(obs)
        if batch.shape[1] > N_SENSED:  # reception flags: a reading flagged 0 is missing
            flags = batch[:, N_SENSED:] > 0.5
            batch = batch[:, :N_SENSED].copy()
            batch[:, :3] = np.where(flags, batch[:, :3], np.nan)
        n = len(batch)
        mem, inner = (None, None) if state is None else state
        if mem is None or mem.shape != (n, self.memory_size):
            mem, inner = self.initial(n), None
        elif episode_start is not None:
            new = np.asarray(episode_start, dtype=bool).reshape(n)
            if new.any():
                mem = mem.copy()
                mem[new] = self.initial(int(new.sum()))
        else:
            mem = mem.copy()
        estimate, valid = self._estimate(mem, batch)
        action, inner = self.controller.predict(
            np.nan_to_num(estimate),
            state=inner,
            episode_start=episode_start,
            deterministic=deterministic,
        )
        fy = np.asarray(action, dtype=np.float64).reshape(n)
        ok = valid.all(axis=1) & np.isfinite(fy)
        fy = np.where(ok, np.clip(fy, 0.0, self._cap), self.fallback_force)
        action = fy.astype(np.float32)[:, None]
        return (action[0] if obs.ndim == 1 else action), (mem, inner)

    def initial(self, n: int) -> np.ndarray:
        """The memory of ``n`` cars at an episode's start: the estimator's, the detector's."""
        parts = [self.estimator.initial(n)]
        if self.detector is not None:
            parts.append(self.detector.initial(n))
        return np.concatenate(parts, axis=1)

    def _estimate(self, mem: np.ndarray, batch: np.ndarray):
        """The estimator's step (memory in place) behind the detector, if any: ``(estimate,
        valid (N, 3))``, every reading of a car in alarm invalid."""
        if self.detector is None:
            return self.estimator.step(mem, batch, self.freeze_samples)
        m = self.estimator.memory_size
        est_mem, det_mem = mem[:, :m], mem[:, m:]
        stuck = self.detector.stuck(det_mem, batch[:, :3])
        nu = np.zeros((len(batch), 2))
        estimate, valid = self.estimator.step(est_mem, batch, self.freeze_samples, stuck, nu)
        alarm = self.detector.alarm(det_mem, nu)  # both memories are views of mem
        return estimate, valid & ~alarm[:, None]

    def __repr__(self) -> str:
        det = "" if self.detector is None else f", {self.detector!r}"
        return f"Estimated({self.controller!r}, {self.estimator!r}{det})"


def integrated_skyhook(
    c_sky: float = 2000.0, sensors: Sensors | Mapping[str, Any] | None = None, **kwargs
) -> Estimated:
    """Sky-hook on band-limited integrated acceleration: ``Estimated(Skyhook(c_sky),
    IntegratingEstimator(sensors=sensors, **kwargs))``."""
    return Estimated(Skyhook(c_sky), IntegratingEstimator(sensors=sensors, **kwargs))
