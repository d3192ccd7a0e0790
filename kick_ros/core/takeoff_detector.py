"""Take-off from sampled joint states and toe forces: the same code live and offline.

The monitor feeds it ``/joint_states`` and ``/toe_force/wrench`` as they arrive; tests,
playback and ``kick run`` feed it a simulated :class:`~kick_ros.core.simulate.Trajectory`
or a recorded bag. Pure Python over the core's kinematics (no rclpy).

Rules (shared/design/model.md: take-off is the first instant after t = 0 at which the toe,
having been in contact, leaves the wall):

* A *sample* is a time with a joint state (angles ankle, knee, hip in rad, rail y4 in m,
  and their rates) and, normally, the toe force of the same time stamp.
* **Contact** is seen at a sample when its normal force ``f_N > 0``, or *within the
  interval* from the previous sample when the leg's y momentum grew by more than
  ``impulse_threshold_ns`` over it. The second rule is physics, not a heuristic: the rail
  carries no y force, so ``M (dG_y/dt(t_k) - dG_y/dt(t_{k-1})) = int f_N dt`` over the
  interval, exactly. It is what makes a stiff impact visible at all: with the paper's wall
  (K = 1.7e7 N/m) an impact contact lasts about 0.3 ms and falls between two 1 kHz samples,
  so no sample has ``f_N > 0``.
* **Take-off** is the first sample after contact has been seen at which ``f_N == 0`` (the
  toe is free at that instant). Its time is that sample's time, so it is at most one
  sample period after the true take-off; the velocity is ``dG_y/dt`` at that sample, which
  equals the take-off velocity exactly (no y force acts after take-off), up to the
  accuracy of the joint states.
* Without force samples (``f_N`` unknown at a sample), take-off is declared at a sample
  after contact whose following interval shows no momentum change (decided one sample
  later).
* With ``force_may_lag`` (a leg seen through hardware: the force sensor and the motors are
  not sampled together, so the force paired with a joint state may be a period or more
  older), a sample with ``f_N == 0`` after contact is a take-off only once the following
  interval shows no momentum change (decided one sample later, as without force): a zero
  read before an impact's momentum arrived, or the first code step of a push beside a
  force not yet risen, is not taken for a take-off. The time is then that of the sample
  the force confirmed, up to the lag later than the true take-off; the velocity is that of
  the confirming sample (constant after take-off, so exact, and one period further from
  the contact: a joint state just after an impact can mix replies of drivers sampled
  before and after its end, 1.539 beside the rig's 1.602 m/s once in 17 emulated kicks,
  with a change to the next state below the threshold).
* Samples must come in increasing time; a sample not after the last one processed (the
  simulator republishes ``t = 0`` while it holds) is ignored and counted.

Live data arrives as two streams; :meth:`TakeoffDetector.add_joint_state` and
:meth:`TakeoffDetector.add_wrench` pair them by stamp and process a stamp as soon as both
halves are there (or when a later stamp completes, with the missing half unknown).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from . import model
from .errors import SimulationError
from .params import RobotParams

__all__ = ["TakeoffDetector", "TakeoffEstimate", "detect_takeoff", "detect_takeoff_trajectory",
           "detector_from_parameters", "DEFAULT_IMPULSE_THRESHOLD_NS",
           "cog_velocity_from_joints"]

#: Least y-momentum change over one sample interval (N s) that counts as a contact. The
#: integrator conserves the leg's free-flight momentum to ~1e-9 N s; a real leg's encoder
#: noise needs a larger value (see the ``impulse_threshold_ns`` parameters).
DEFAULT_IMPULSE_THRESHOLD_NS = 1e-5
#: Stamps are paired to the nanosecond.
_NS = 1_000_000_000
#: Unpaired stamps kept at most (older ones are processed with the missing half unknown).
_MAX_PENDING = 64


def cog_velocity_from_joints(pre: np.ndarray, positions: Sequence[float],
                             velocities: Sequence[float]) -> float:
    """dG_y/dt of the whole leg in m/s from one joint state.

    Args:
        pre: :func:`kick_ros.core.model.precompute` vector of the leg.
        positions: ankle, knee, hip relative angles (rad) and rail y4 (m).
        velocities: their rates (rad/s, m/s).
    """
    # model.absolute_from_joint's arithmetic on plain floats (the same bits: this runs for
    # every joint state, and numpy's per-call cost was most of it); the map is linear, so
    # the rates map alike
    t1, t2, t3, y4 = (float(q) for q in positions[:4])
    w1, w2, w3, dy4 = (float(q) for q in velocities[:4])
    phi3 = t3
    phi2 = t2 + phi3
    dphi3 = w3
    dphi2 = w2 + dphi3
    x = np.array((y4, t1 + phi2, phi2, phi3, dy4, w1 + dphi2, dphi2, dphi3))
    return float(model.cog_velocity_y(x, pre))


@dataclass(frozen=True)
class TakeoffEstimate:
    """A take-off found in samples. SI units.

    Attributes:
        takeoff_time: time of the first sample with the toe free after contact, s (at most
            one sample period after the true take-off).
        velocity: dG_y/dt at that sample, m/s (the take-off velocity).
        last_contact_time: the sample before it, s (the true take-off lies in
            ``(last_contact_time, takeoff_time]``).
        contact_start: time of the sample at which contact was first seen, s.
        peak_normal_force: largest sampled f_N up to take-off, N (0 if the contact fell
            between samples).
        impulse: normal impulse from the first sample to take-off, N s (total mass times
            the change of dG_y/dt).
        n_samples: samples processed up to take-off.
    """

    takeoff_time: float
    velocity: float
    last_contact_time: float
    contact_start: float
    peak_normal_force: float
    impulse: float
    n_samples: int

    def to_json_dict(self) -> dict[str, float | int]:
        """Plain JSON-ready mapping."""
        return {k: getattr(self, k) for k in ("takeoff_time", "velocity", "last_contact_time",
                                             "contact_start", "peak_normal_force", "impulse",
                                             "n_samples")}


class TakeoffDetector:
    """Finds contact, take-off and the take-off COG velocity in a stream of samples.

    Args:
        params: the leg (its masses and lengths give dG_y/dt from joint states).
        impulse_threshold_ns: least momentum change over an interval that counts as a
            contact, N s (>= 0).
        force_may_lag: a zero force is a take-off only once the next interval confirms it
            (see the module docstring); for forces not sampled with the joint states.
    """

    def __init__(self, params: RobotParams | None = None, *,
                 impulse_threshold_ns: float = DEFAULT_IMPULSE_THRESHOLD_NS,
                 force_may_lag: bool = False) -> None:
        if isinstance(impulse_threshold_ns, bool) or not isinstance(impulse_threshold_ns,
                                                                    (int, float)) \
                or not (math.isfinite(impulse_threshold_ns) and impulse_threshold_ns >= 0.0):
            raise SimulationError(f"impulse_threshold_ns: expected a finite number >= 0 N s, "
                                  f"got {impulse_threshold_ns!r}")
        self.params = params or RobotParams()
        self._pre = model.precompute(self.params)
        self._mass = float(self.params.total_mass)
        if not isinstance(force_may_lag, bool):
            raise SimulationError(f"force_may_lag: expected true or false, got {force_may_lag!r}")
        self.impulse_threshold_ns = float(impulse_threshold_ns)
        self.force_may_lag = force_may_lag
        self.reset()

    def reset(self) -> None:
        """Forget every sample (a new kick)."""
        self.result: TakeoffEstimate | None = None
        self.contact_seen = False
        self.contact_start: float | None = None
        self.in_contact: bool | None = None
        self.peak_normal_force = 0.0
        self.n_samples = 0
        self.n_ignored = 0
        self.velocity: float | None = None
        self._last_t_ns: int | None = None
        self._v0: float | None = None
        self._v_prev: float | None = None
        self._t_prev: float | None = None
        # (t, v, t_prev, through_motors) of a take-off decided one sample later
        self._candidate: tuple[float, float, float, bool] | None = None
        self._pending: dict[int, list] = {}

    # ------------------------------------------------------------------ live input
    def add_joint_state(self, t_s: float, positions: Sequence[float],
                        velocities: Sequence[float]) -> TakeoffEstimate | None:
        """One joint state at ``t_s`` (s): ankle, knee, hip (rad) and rail (m), and rates.

        Returns the take-off estimate once found (also kept in :attr:`result`).
        """
        if len(positions) < 4 or len(velocities) < 4:
            self.n_ignored += 1
            return self.result
        self._slot(t_s)[0] = (tuple(float(v) for v in positions[:4]),
                              tuple(float(v) for v in velocities[:4]))
        return self._drain(_to_ns(t_s))

    def add_wrench(self, t_s: float, f_t_n: float, f_n_n: float) -> TakeoffEstimate | None:
        """One toe force at ``t_s`` (s): tangential and normal force of the wall, N."""
        self._slot(t_s)[1] = float(f_n_n)
        return self._drain(_to_ns(t_s))

    def _slot(self, t_s: float) -> list:
        key = _to_ns(t_s)
        slot = self._pending.get(key)
        if slot is None:
            slot = self._pending[key] = [None, None]
        return slot

    def _drain(self, key: int) -> TakeoffEstimate | None:
        """Process every pending stamp up to ``key`` once ``key`` is complete; keep the
        pending set bounded."""
        slot = self._pending.get(key)
        if slot is not None and slot[0] is not None and slot[1] is not None:
            for k in sorted(t for t in self._pending if t <= key):
                self._process_slot(k)
        while len(self._pending) > _MAX_PENDING:
            self._process_slot(min(self._pending))
        return self.result

    def _process_slot(self, key: int) -> None:
        js, f_n = self._pending.pop(key)
        if js is None:  # a force without its joint state: contact information only
            if f_n is not None and (self._last_t_ns is None or key > self._last_t_ns):
                self._see_force(key / _NS, f_n)
            return
        self.add_sample(key / _NS, js[0], js[1], f_n)

    # ------------------------------------------------------------------ one sample
    def add_sample(self, t_s: float, positions: Sequence[float], velocities: Sequence[float],
                   f_n_n: float | None) -> TakeoffEstimate | None:
        """One complete sample: joint state and normal force (None if unknown) at ``t_s``."""
        return self.add_velocity_sample(
            t_s, cog_velocity_from_joints(self._pre, positions, velocities), f_n_n)

    def add_velocity_sample(self, t_s: float, velocity_m_s: float,
                            f_n_n: float | None) -> TakeoffEstimate | None:
        """One complete sample given as the leg's dG_y/dt (m/s, what :meth:`add_sample`
        computes from the joint state) and the normal force (N, None if unknown)."""
        key = _to_ns(t_s)
        if self._last_t_ns is not None and key <= self._last_t_ns:
            self.n_ignored += 1
            return self.result
        self._last_t_ns = key
        t = key / _NS
        v = float(velocity_m_s)
        if not math.isfinite(v):
            self.n_ignored += 1
            return self.result
        self.n_samples += 1
        self.velocity = v
        if self._v0 is None:
            self._v0 = v
        if self.result is not None:
            return self.result
        impulse = 0.0 if self._v_prev is None else self._mass * (v - self._v_prev)
        interval_contact = impulse > self.impulse_threshold_ns
        if self._candidate is not None:  # decided one sample later
            if interval_contact:
                self._candidate = None
            else:
                t_c, v_c, t_p, through_motors = self._candidate
                # seen through motors, the velocity is the confirming sample's: the joint
                # state right after an impact can mix drivers' replies from before and after
                # its end (1.539 beside 1.602 m/s on the emulated rig), with a change to the
                # next one below the threshold; one period later the leg is long free
                self._finish(t_c, v if through_motors else v_c, t_p)
                return self.result
        if f_n_n is not None:
            self._see_force(t, f_n_n)
        if interval_contact and not self.contact_seen:
            self.contact_seen = True
            self.contact_start = t
        if self.contact_seen and (f_n_n is not None and not f_n_n > 0.0):
            if self.force_may_lag:
                self._candidate = (t, v, t if self._t_prev is None else self._t_prev, True)
            else:
                self._finish(t, v, t if self._t_prev is None else self._t_prev)
        elif self.contact_seen and f_n_n is None and interval_contact:
            self._candidate = (t, v, t if self._t_prev is None else self._t_prev, False)
        self._v_prev = v
        self._t_prev = t
        return self.result

    def _see_force(self, t: float, f_n: float) -> None:
        if not math.isfinite(f_n):
            self.n_ignored += 1
            return
        self.in_contact = f_n > 0.0
        if self.result is None and f_n > 0.0:
            self.peak_normal_force = max(self.peak_normal_force, f_n)
            if not self.contact_seen:
                self.contact_seen = True
                self.contact_start = t

    def _finish(self, t: float, v: float, t_prev: float) -> None:
        assert self.contact_start is not None and self._v0 is not None
        self.result = TakeoffEstimate(
            takeoff_time=t, velocity=v, last_contact_time=t_prev,
            contact_start=self.contact_start, peak_normal_force=self.peak_normal_force,
            impulse=self._mass * (v - self._v0), n_samples=self.n_samples)


def detector_from_parameters(values: Mapping[str, Any] | None,
                             params: RobotParams | None = None) -> TakeoffDetector:
    """A detector with the monitor's take-off parameters ``values`` (its parameter names:
    ``takeoff_impulse_threshold_ns`` in N s, ``takeoff_force_may_lag``; the monitor's own
    values, or :func:`kick_ros.hardware.resolution.monitor_parameters` of a leg seen through
    motor drivers); None = the defaults, for simulated states."""
    if values is None:
        return TakeoffDetector(params)
    return TakeoffDetector(params,
                           impulse_threshold_ns=float(values["takeoff_impulse_threshold_ns"]),
                           force_may_lag=bool(values["takeoff_force_may_lag"]))


def _to_ns(t_s: float) -> int:
    return int(round(float(t_s) * _NS))


def detect_takeoff(t: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                   f_N: np.ndarray | None, params: RobotParams | None = None, *,
                   impulse_threshold_ns: float = DEFAULT_IMPULSE_THRESHOLD_NS,
                   force_may_lag: bool = False) -> TakeoffEstimate | None:
    """Run :class:`TakeoffDetector` over arrays of samples; None without take-off.

    Args:
        t: sample times in s, shape (n,), increasing.
        positions, velocities: (n, 4) ankle, knee, hip (rad, rad/s) and rail (m, m/s).
        f_N: (n,) normal force in N, or None if unknown.
        impulse_threshold_ns, force_may_lag: :class:`TakeoffDetector`'s.
    """
    t = np.asarray(t, dtype=float)
    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    n = t.shape[0]
    if positions.shape != (n, 4) or velocities.shape != (n, 4):
        raise SimulationError(f"positions/velocities: expected shape ({n}, 4), got "
                              f"{positions.shape} and {velocities.shape}")
    if f_N is not None and np.shape(f_N) != (n,):
        raise SimulationError(f"f_N: expected shape ({n},), got {np.shape(f_N)}")
    det = TakeoffDetector(params, impulse_threshold_ns=impulse_threshold_ns,
                          force_may_lag=force_may_lag)
    for k in range(n):
        if det.add_sample(t[k], positions[k], velocities[k],
                          None if f_N is None else float(f_N[k])) is not None:
            break
    return det.result


def detect_takeoff_trajectory(traj, params: RobotParams | None = None, *,
                              use_force: bool = True,
                              impulse_threshold_ns: float = DEFAULT_IMPULSE_THRESHOLD_NS,
                              force_may_lag: bool = False) -> TakeoffEstimate | None:
    """:func:`detect_takeoff` on a :class:`~kick_ros.core.simulate.Trajectory`'s samples
    (what encoders and the force sensor would have reported at those times)."""
    positions = np.column_stack([traj.theta, traj.y4])
    velocities = np.column_stack([traj.dtheta, traj.dy4])
    return detect_takeoff(traj.t, positions, velocities, traj.f_N if use_force else None,
                          params, impulse_threshold_ns=impulse_threshold_ns,
                          force_may_lag=force_may_lag)
