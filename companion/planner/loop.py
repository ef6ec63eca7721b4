"""The autopilot's velocity loop, as the planner predicts it: what a setpoint sequence does.

A multicopter does not fly the velocity it is sent: the firmware's own controller follows
it. PX4 feeds the setpoint to a PI loop on an airframe with drag (a step reaches ~75 % in
2 s and creeps on; after a stop the wound-up integrator keeps the vehicle drifting);
ArduCopter shapes it into a smooth reference and tracks that with feed-forward (90 % in
1.3 s). ``LoopParams`` are that structure's numbers, fitted on SITL by ``scp-sim calibrate``
(docs/vehicle-model.md); ``LOOP_PRESETS`` holds the fits. Without its limits the loop is
linear, per axis (north, east, down alike):

    r' = (w - r) / tau_s               shaped reference (w itself when tau_s = 0)
    I' = r - v                         the controller's integral
    c  = k_ff r' + k_p (r - v) + k_i I the acceleration it demands
    a' = (c - a) / tau_a               airframe lag
    v' = a - d v                       linear drag d
    x' = v

with w(t) = u(t - delay). Discretised exactly for a piecewise-constant setpoint over dt
(zero-order hold), positions are ``x0 + free(v0, internal state, pending setpoints) + A u``
with a (T+1, T) matrix A: the rollout stays one matrix product. ``LoopObserver`` keeps the
internal state (a, I, r) from the setpoints actually sent and the velocity measured; the
integral follows exactly what the firmware integrates (setpoint minus its own velocity
estimate, which is what LOCAL_POSITION_NED reports).

The observer also measures how far the reported position strays from what the reported
velocity integrates to (PX4 SIH: 0.23 m/s, correlated over ~4 s; a real GPS-based estimate
wanders too). The planner plans in that position's frame, so it predicts the drift on:
``drift * tau (1 - exp(-t / tau))``, the expectation of a Gauss-Markov drift with
correlation time ``drift_tau_s``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.linalg import expm

from companion.errors import PlannerError

# discretisations kept by LoopObserver, keyed by the step in 0.1 ms: the gaps between
# odometry and setpoints take a few hundred values, and each expm costs ~0.1 ms
STEP_CACHE_SIZE = 4096


@dataclass(frozen=True)
class LoopParams:
    """One autopilot's horizontal velocity loop (s, 1/s, 1/s^2; see the module docstring)."""

    delay_s: float = 0.05
    shape_tau_s: float = 0.0
    vel_p_1_s: float = 1.5548
    vel_i_1_s2: float = 0.3734
    accel_ff: float = 0.0
    accel_tau_s: float = 0.103
    drag_1_s: float = 0.8708
    drift_m_s: float = 0.229  # the estimate's position drift, standard deviation per axis
    drift_tau_s: float = 4.36  # ... and its correlation time

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise PlannerError(f"dynamics.loop.{f.name} must be a finite number, got {v!r}")
            if v < 0:
                raise PlannerError(f"dynamics.loop.{f.name} must be >= 0, got {v!r}")
        for name in ("vel_p_1_s", "accel_tau_s", "drift_tau_s"):
            if getattr(self, name) <= 0:
                raise PlannerError(f"dynamics.loop.{name} must be > 0, got {getattr(self, name)}")
        if self.delay_s > 1.0:
            raise PlannerError(f"dynamics.loop.delay_s must be <= 1, got {self.delay_s}")

    @classmethod
    def from_dict(cls, data: dict) -> LoopParams:
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise PlannerError(f"dynamics.loop: unknown key dynamics.loop.{sorted(unknown)[0]}")
        return cls(**data)


# Fitted by scp-sim calibrate on the SITL firmware of ../shared/sitl (docs/vehicle/).
LOOP_PRESETS: dict[str, LoopParams] = {
    "px4": LoopParams(),
    "ardupilot": LoopParams(delay_s=0.1, shape_tau_s=0.5715, vel_p_1_s=4.3682,
                            vel_i_1_s2=0.9288, accel_ff=0.4688, accel_tau_s=0.2102,
                            drag_1_s=0.0, drift_m_s=0.022, drift_tau_s=3.03),
}


@dataclass(frozen=True)
class LoopState:
    """The loop's state besides position and velocity: ``internal`` (n, 3) rows a, I (and r
    with shaping) per axis north/east/down; ``pending`` (D, 3) the setpoints sent but not yet
    acted on (the delay), oldest first."""

    internal: np.ndarray
    pending: np.ndarray
    drift: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) m/s, see module


class LoopModel:
    """The loop discretised for steps of dt_s: s[k+1] = F s[k] + G w[k], s = [x, v, a, I, r]."""

    def __init__(self, params: LoopParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = float(dt_s)
        self.shaped = params.shape_tau_s > 0
        self.n = 5 if self.shaped else 4  # x, v, a, I (, r)
        self.delay_steps = round(params.delay_s / dt_s)
        self.F, self.G = self._discrete(dt_s)

    def _continuous(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        n = self.n
        A = np.zeros((n, n))
        B = np.zeros(n)
        X, V, ACC, INT = 0, 1, 2, 3
        A[X, V] = 1.0
        A[V, ACC], A[V, V] = 1.0, -p.drag_1_s
        # demand c = k_ff r' + k_p (r - v) + k_i I, with r = w when unshaped
        demand, demand_w = np.zeros(n), 0.0
        demand[V], demand[INT] = -p.vel_p_1_s, p.vel_i_1_s2
        A[INT, V] = -1.0
        if self.shaped:
            R = 4
            A[R, R], B[R] = -1.0 / p.shape_tau_s, 1.0 / p.shape_tau_s
            A[INT, R] = 1.0
            demand[R] = p.vel_p_1_s - p.accel_ff / p.shape_tau_s
            demand_w = p.accel_ff / p.shape_tau_s
        else:
            B[INT] = 1.0
            demand_w = p.vel_p_1_s
        A[ACC] += demand / p.accel_tau_s
        A[ACC, ACC] -= 1.0 / p.accel_tau_s
        B[ACC] += demand_w / p.accel_tau_s
        return A, B

    def _discrete(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        A, B = self._continuous()
        n = self.n
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n] = A, B
        E = expm(M * dt_s)
        return E[:n, :n], E[:n, n]

    def steady(self, vel: np.ndarray) -> LoopState:
        """Cruising at vel (3,): no acceleration, the integral that holds it against drag,
        the reference (and every pending setpoint) at vel."""
        p = self.params
        vel = np.asarray(vel, dtype=float)
        rows = [np.zeros(3), vel * p.drag_1_s / p.vel_i_1_s2 if p.vel_i_1_s2 > 0 else
                np.zeros(3)]
        if self.shaped:
            rows.append(vel.copy())
        return LoopState(np.array(rows), np.tile(vel, (self.delay_steps, 1)))

    def control_matrix(self, T: int) -> np.ndarray:
        """A (T+1, T): effect of the setpoint of step k on the position at step t."""
        h = self._impulse(T + 1)  # h[j]: position j steps after one step of unit input
        lag = np.arange(T + 1)[:, None] - np.arange(T)[None, :] - self.delay_steps
        return np.where(lag >= 1, h[np.clip(lag, 0, T)], 0.0)

    def _impulse(self, steps: int) -> np.ndarray:
        h = np.zeros(steps + 1)
        s = self.G.copy()
        for j in range(1, steps + 1):
            h[j] = s[0]
            s = self.F @ s
        return h

    def free_response(self, T: int, vel: np.ndarray, state: LoopState | None) -> np.ndarray:
        """(T+1, 3) displacement with every future setpoint zero: the motion under way
        (velocity, internal state) plus the pending setpoints still to act."""
        state = self.steady(vel) if state is None else state
        phi, h_pending = self._free_matrices(T)
        s = np.empty((self.n - 1, 3))
        s[0] = vel
        s[1:] = state.internal
        tau = self.params.drift_tau_s
        t = np.arange(T + 1) * self.dt_s
        drift = (tau * (1.0 - np.exp(-t / tau)))[:, None] * state.drift[None, :]
        return phi @ s + h_pending @ state.pending + drift

    def _free_matrices(self, T: int) -> tuple[np.ndarray, np.ndarray]:
        """phi (T+1, n-1): position at step t per unit initial state (v, a, I, r), and
        (T+1, D): per unit pending setpoint k (acting during step k). Cached per T."""
        cached = getattr(self, "_free_cache", None)
        if cached is not None and cached[0] == T:
            return cached[1], cached[2]
        phi = np.zeros((T + 1, self.n))
        row = np.eye(self.n)[0]
        for t in range(T + 1):
            phi[t] = row
            row = row @ self.F
        h = self._impulse(T + 1)
        lag = np.arange(T + 1)[:, None] - np.arange(self.delay_steps)[None, :]
        h_pending = np.where(lag >= 1, h[np.clip(lag, 0, T + 1)], 0.0)
        self._free_cache = (T, phi[:, 1:], h_pending)
        return phi[:, 1:], h_pending

    def advance(self, vel: np.ndarray, state: LoopState, u: np.ndarray
                ) -> tuple[np.ndarray, LoopState]:
        """One step of dt_s with setpoint u (3,) sent now: (velocity, state) afterwards."""
        s = np.zeros((self.n, 3))
        s[1] = vel
        s[2:] = state.internal
        if self.delay_steps:
            w, pending = state.pending[0], np.vstack([state.pending[1:], u])
        else:
            w, pending = np.asarray(u, dtype=float), state.pending
        s = self.F @ s + self.G[:, None] * w[None, :]
        return s[1].copy(), LoopState(s[2:].copy(), pending, state.drift)

    def brake_controls(self, T: int, vel: np.ndarray, state: LoopState | None) -> np.ndarray:
        """(T, 3) the setpoints that stop the vehicle (``compensated(0)`` at every step from
        the predicted state): zero on a loop without an integrator, a counter-steer that
        fades as the integral unwinds on PX4's. One product with a cached (T, n-1+D) matrix:
        the braked loop is linear and autonomous."""
        state = self.steady(vel) if state is None else state
        z0 = np.vstack([np.asarray(vel, dtype=float)[None, :], state.internal, state.pending])
        return self._brake_matrix(T) @ z0

    def _brake_matrix(self, T: int) -> np.ndarray:
        cached = getattr(self, "_brake_cache", None)
        if cached is not None and cached[0] == T:
            return cached[1]
        p = self.params
        ns, D = self.n - 1, self.delay_steps  # s = [v, a, I, (r)] (position does not feed back)
        gain = np.zeros(ns + D)  # u = -(k_i / k_p) I, as compensated(0)
        if not self.shaped:
            gain[2] = -p.vel_i_1_s2 / p.vel_p_1_s
        Fs, Gs = self.F[1:, 1:], self.G[1:]
        Fz = np.zeros((ns + D, ns + D))
        Fz[:ns, :ns] = Fs
        if D == 0:
            Fz[:ns] += np.outer(Gs, gain)
        else:
            Fz[:ns, ns] = Gs  # the oldest pending setpoint acts now
            Fz[ns:-1, ns + 1:] = np.eye(D - 1)
            Fz[-1] = gain  # the setpoint sent now joins the queue
        rows = np.empty((T, ns + D))
        row = gain.copy()
        for k in range(T):
            rows[k] = row
            row = row @ Fz
        self._brake_cache = (T, rows)
        return rows

    def compensated(self, vel_ned_m_s: np.ndarray, state: LoopState) -> np.ndarray:
        """The setpoint (3,) that makes the controller demand what it would at a steady
        ``vel_ned_m_s``: the integral's excess is taken out (a brake from a long cruise on
        PX4 counter-steers instead of drifting on). A shaped loop (ArduCopter) integrates
        against its own reference, which a setpoint cannot undo: its setpoint is the target."""
        p = self.params
        target = np.asarray(vel_ned_m_s, dtype=float)
        if p.vel_i_1_s2 <= 0 or self.shaped:
            return target.copy()
        integral = state.internal[1]
        held = target * p.drag_1_s / p.vel_i_1_s2
        return target - p.vel_i_1_s2 / p.vel_p_1_s * (integral - held)


class LoopObserver:
    """The loop's state from the setpoints sent (``sent``) and the velocity measured
    (``measured``), in continuous time: setpoints may come at any rate, and ``state_for``
    gives the state on the grid of the model the planner uses."""

    HISTORY_S = 2.0  # setpoints kept (for the delay)
    DRIFT_WINDOW_S = 1.0

    def __init__(self, params: LoopParams) -> None:
        self.params = params
        self._model = LoopModel(params, 0.05)  # the continuous system; any dt works below
        self._steps: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.reset(np.zeros(3), 0.0)

    def reset(self, vel: np.ndarray, now_s: float) -> None:
        """Start from a steady cruise at vel (3,): when our setpoint stream (re)starts."""
        self.vel = np.asarray(vel, dtype=float).copy()
        self.internal = self._model.steady(self.vel).internal
        self.time_s = float(now_s)
        self._sent: list[tuple[float, np.ndarray]] = [(-np.inf, self.vel.copy())]
        self._track: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque()
        self.drift = np.zeros(3)

    def measured(self, vel: np.ndarray, pos: np.ndarray | None = None,
                 time_s: float | None = None) -> None:
        """The autopilot's velocity estimate (3,) replaces the model's; with its position
        (3,) and time, the drift estimate is updated too."""
        self.vel = np.asarray(vel, dtype=float).copy()
        if pos is not None and time_s is not None:
            self._track_drift(np.asarray(pos, dtype=float), float(time_s))

    def _track_drift(self, pos: np.ndarray, time_s: float) -> None:
        """Drift = (position change - integrated velocity) / time over the last DRIFT_WINDOW_S
        (long enough that position noise of a few cm averages out)."""
        track = self._track
        if track and time_s <= track[-1][0]:
            return
        integral = np.zeros(3)
        if track:
            t0, _, i0, v0 = track[-1]
            integral = i0 + 0.5 * (v0 + self.vel) * (time_s - t0)
        track.append((time_s, pos, integral, self.vel.copy()))
        while len(track) > 2 and track[1][0] <= time_s - self.DRIFT_WINDOW_S:
            track.popleft()
        t0, p0, i0, _ = track[0]
        span = time_s - t0
        if span >= 0.5 * self.DRIFT_WINDOW_S:
            self.drift = ((pos - p0) - (integral - i0)) / span
            self.drift[2] = 0.0  # the drift is horizontal (altitude is held by the autopilot)

    def sent(self, u: np.ndarray, now_s: float) -> None:
        """Setpoint u (3,) sent at now_s (it acts delay_s later)."""
        self._advance(now_s)
        self._sent.append((float(now_s), np.asarray(u, dtype=float).copy()))
        while len(self._sent) > 2 and self._sent[1][0] < now_s - self.HISTORY_S:
            self._sent.pop(0)

    def _acting(self, at_s: float) -> np.ndarray:
        """The setpoint the autopilot acts on at time at_s (sent delay_s before)."""
        u = self._sent[0][1]
        for t, v in self._sent:
            if t <= at_s - self.params.delay_s + 1e-9:
                u = v
        return u

    def _advance(self, to_s: float) -> None:
        d = self.params.delay_s
        t = self.time_s
        while t < to_s - 1e-9:
            changes = [ts + d for ts, _ in self._sent if t + 1e-9 < ts + d < to_s - 1e-9]
            end = min(changes) if changes else to_s
            F, G = self._step(end - t)
            s = np.vstack([np.zeros((1, 3)), self.vel[None, :], self.internal])
            s = F @ s + G[:, None] * self._acting(t)[None, :]
            self.vel, self.internal = s[1].copy(), s[2:].copy()
            t = end
        self.time_s = max(self.time_s, to_s)

    def _step(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(h, 4)
        if key not in self._steps:
            if len(self._steps) >= STEP_CACHE_SIZE:
                self._steps.clear()
            self._steps[key] = self._model._discrete(key)
        return self._steps[key]

    def state_for(self, model: LoopModel, now_s: float) -> tuple[np.ndarray, LoopState]:
        """(velocity, LoopState) at now_s for a planner on model's grid: its pending rows
        are the setpoints already sent that act during its first delay steps."""
        self._advance(now_s)
        pending = np.array([self._acting(now_s + k * model.dt_s)
                            for k in range(model.delay_steps)]).reshape(-1, 3)
        return self.vel.copy(), LoopState(self.internal.copy(), pending, self.drift.copy())
