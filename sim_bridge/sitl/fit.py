"""Fit the stand-in's vehicle model to recorded firmware step responses, and compare them.

``simulate`` flies a step program on :class:`sim_bridge.physics.vehicle.Vehicle`, giving a
:class:`StepRecord` like the firmware's; ``fit`` adjusts chosen ``VehicleParams`` fields by
least squares on the horizontal velocity of the whole program (scipy); ``metrics`` reduces a
record to per-manoeuvre figures (rise times, the reversal's zero crossing, what is left after
a stop) so that firmware and stand-in can be compared within a stated band (``BANDS``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from sim_bridge.physics.vehicle import Vehicle, VehicleParams
from sim_bridge.sitl.steps import StepRecord

SIM_DT_S = 0.01
# VehicleParams fields fitted for each controller structure, with their bounds.
FIELDS_UNSHAPED = {  # PX4: the offboard velocity setpoint goes to the PI loop as is
    "delay_s": (0.0, 0.5), "vel_p_1_s": (0.1, 10.0), "vel_i_1_s2": (0.0, 5.0),
    "accel_tau_s": (0.01, 1.0), "accel_max_m_s2": (0.5, 20.0), "drag_1_s": (0.0, 5.0),
}
FIELDS_SHAPED = {  # ArduPilot: jerk- and acceleration-limited reference with feed-forward
    **FIELDS_UNSHAPED, "shape_tau_s": (0.01, 3.0), "shape_accel_m_s2": (0.5, 20.0),
    "shape_jerk_m_s3": (0.5, 200.0), "accel_ff": (0.0, 1.5),
}
# The stand-in must stay this close to the firmware (metrics of the same program), per
# personality: PX4 SIH's velocity estimate is noisy (~0.1 m/s) and its response after a stop
# varies by +-0.1 of the change between identical manoeuvres of one session (three flown by
# scp-sim calibrate, docs/vehicle-model.md); ArduCopter repeats itself within 0.02.
BANDS = {
    "px4": {"rms_m_s": 0.12, "time_abs_s": 0.3, "time_rel": 0.25, "level": 0.15,
            "speed_m_s": 0.15},
    "ardupilot": {"rms_m_s": 0.06, "time_abs_s": 0.15, "time_rel": 0.15, "level": 0.06,
                  "speed_m_s": 0.06},
}


def simulate(params: VehicleParams, record: StepRecord, source: str = "scp-sim vehicle"
             ) -> StepRecord:
    """The record's program flown by the stand-in's vehicle, sampled at the record's times."""
    v = Vehicle(params, np.array([0.0, 0.0, -2.5]))
    t_end = sum(s.duration_s for s in record.segments)
    n = round(t_end / SIM_DT_S)
    t = np.arange(1, n + 1) * SIM_DT_S
    vel = np.empty((n, 3))
    pos = np.empty((n, 3))
    sp = np.empty((n, 3))
    bounds = np.cumsum([s.duration_s for s in record.segments])
    for i in range(n):
        seg = record.segments[min(int(np.searchsorted(bounds, i * SIM_DT_S, side="right")),
                                  len(record.segments) - 1)]
        sp[i] = seg.vel_ned_m_s
        v.step(SIM_DT_S, sp[i])
        vel[i], pos[i] = v.vel_ned_m_s, v.pos_ned_m
    at = np.clip(record.t_s, t[0], t[-1])
    pick = lambda a: np.stack([np.interp(at, t, a[:, k]) for k in range(3)], axis=1)  # noqa: E731
    return StepRecord(source, record.t_s.copy(), record.vel_sp_ned_m_s.copy(), pick(vel),
                      pick(pos), record.segments)


def velocity_error(params: VehicleParams, record: StepRecord) -> np.ndarray:
    """(N, 2) horizontal velocity of the stand-in minus the record's."""
    return simulate(params, record).vel_ned_m_s[:, :2] - record.vel_ned_m_s[:, :2]


def fit(record: StepRecord, base: VehicleParams, fields: dict[str, tuple[float, float]]
        ) -> tuple[VehicleParams, float]:
    """VehicleParams with ``fields`` fitted to the record; returns them and the RMS error."""
    names = list(fields)
    lo = np.array([fields[k][0] for k in names])
    hi = np.array([fields[k][1] for k in names])
    x0 = np.clip([getattr(base, k) for k in names], lo, hi)

    def residual(x: np.ndarray) -> np.ndarray:
        p = dataclasses.replace(base, **{k: float(val) for k, val in zip(names, x, strict=True)})
        return velocity_error(p, record).ravel()

    sol = least_squares(residual, x0, bounds=(lo, hi), diff_step=1e-3)
    fitted = dataclasses.replace(base, **{k: round(float(val), 4)
                                          for k, val in zip(names, sol.x, strict=True)})
    return fitted, rms(velocity_error(fitted, record))


def drift_error_m(record: StepRecord, window_s: float) -> np.ndarray:
    """(N, 2) position change over window_s minus the integral of the velocity over it."""
    t, p, v = record.t_s, record.pos_ned_m[:, :2], record.vel_ned_m_s[:, :2]
    integral = np.concatenate([np.zeros((1, 2)), np.cumsum(
        0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None], axis=0)])
    end = np.searchsorted(t, t + window_s)
    ok = end < len(t)
    i, j = np.nonzero(ok)[0], end[ok]
    return (p[j] - p[i]) - (integral[j] - integral[i])


def _gm_var(sigma: float, tau: float, window_s: float) -> float:
    """Variance of a Gauss-Markov velocity's displacement over window_s."""
    x = window_s / tau
    return 2.0 * sigma * sigma * tau * tau * (x - 1.0 + math.exp(-x))


def fit_drift(record: StepRecord, short_s: float = 1.0, long_s: float = 3.0
              ) -> tuple[float, float]:
    """(drift_m_s, drift_tau_s) of the Gauss-Markov drift that explains how far the position
    strays from the integrated velocity over short_s and long_s (per-axis variances)."""
    from scipy.optimize import brentq

    v_short = float(np.mean(np.square(drift_error_m(record, short_s))))
    v_long = float(np.mean(np.square(drift_error_m(record, long_s))))
    ratio = v_long / v_short
    k = long_s / short_s
    if not k < ratio < k * k:  # no correlated drift to speak of (or pure ramp)
        return 0.0, 2.0
    tau = brentq(lambda tau: _gm_var(1.0, tau, long_s) / _gm_var(1.0, tau, short_s) - ratio,
                 1e-3, 1e3)
    return math.sqrt(v_short / _gm_var(1.0, tau, short_s)), tau


def rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(err))))


@dataclass(frozen=True)
class Manoeuvre:
    """Figures of one segment's response (s since the segment began, m/s; levels are the
    fraction of the setpoint change achieved). Times are taken only where the response is
    steep (25 %, 50 %); in a slow tail (PX4's integrator) a level is the robust figure."""

    name: str
    t25_s: float | None
    t50_s: float | None
    level_1s: float
    level_2s: float
    reached: float  # at the segment's end
    zero_cross_s: float | None  # reversal: when the old direction's speed crossed zero
    residual_m_s: float  # stop: horizontal speed left over the segment's last second


def _crossing(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
    above = np.nonzero(y >= level)[0]
    return None if len(above) == 0 else float(t[above[0]])


def metrics(record: StepRecord, names: Sequence[str] | None = None) -> list[Manoeuvre]:
    """Per-manoeuvre figures of every segment after the first (or of ``names``)."""
    out = []
    start = 0.0
    for i, seg in enumerate(record.segments):
        end = start + seg.duration_s
        if i > 0 and (names is None or seg.name in names):
            m = (record.t_s >= start) & (record.t_s < end)
            t, v = record.t_s[m] - start, record.vel_ned_m_s[m, :2]
            prev = np.array(record.segments[i - 1].vel_ned_m_s[:2])
            change = np.array(seg.vel_ned_m_s[:2]) - prev
            size = float(np.linalg.norm(change))
            progress = (v - prev) @ (change / size) / size if size > 0 else np.ones(len(t))
            along_old = v @ (prev / np.linalg.norm(prev)) if np.any(prev) else np.zeros(len(t))
            last = t >= seg.duration_s - 1.0
            level_1s, level_2s = np.interp([1.0, 2.0], t, progress)
            reversal = float(np.dot(prev, seg.vel_ned_m_s[:2])) < 0
            stop = not np.any(seg.vel_ned_m_s)
            out.append(Manoeuvre(
                seg.name, _crossing(t, progress, 0.25), _crossing(t, progress, 0.5),
                float(level_1s), float(level_2s), float(np.mean(progress[last])),
                _crossing(t, -along_old, 0.0) if reversal else None,
                float(np.mean(np.linalg.norm(v[last], axis=1))) if stop else math.nan))
        start = end
    return out


def band_violations(firmware: StepRecord, stand_in: StepRecord, band: dict[str, float]
                    ) -> list[str]:
    """Where the stand-in's response leaves ``band`` (one of BANDS) around the firmware's;
    [] when inside."""
    problems = []
    err = rms(stand_in.vel_ned_m_s[:, :2] - firmware.vel_ned_m_s[:, :2])
    if err > band["rms_m_s"]:
        problems.append(f"velocity RMS error {err:.3f} m/s > {band['rms_m_s']}")
    for a, b in zip(metrics(firmware), metrics(stand_in), strict=True):
        for key in ("t25_s", "t50_s", "zero_cross_s"):
            ta, tb = getattr(a, key), getattr(b, key)
            if (ta is None) != (tb is None):
                problems.append(f"{a.name} {key}: firmware {ta}, stand-in {tb}")
            elif ta is not None and abs(ta - tb) > max(band["time_abs_s"], band["time_rel"] * ta):
                problems.append(f"{a.name} {key}: firmware {ta:.2f} s, stand-in {tb:.2f} s")
        for key in ("level_1s", "level_2s", "reached"):
            la, lb = getattr(a, key), getattr(b, key)
            if abs(la - lb) > band["level"]:
                problems.append(f"{a.name} {key}: firmware {la:.3f}, stand-in {lb:.3f} of the "
                                "change")
        residual_gap = abs(a.residual_m_s - b.residual_m_s)
        if math.isfinite(a.residual_m_s) and residual_gap > band["speed_m_s"]:
            problems.append(f"{a.name} residual speed: firmware {a.residual_m_s:.3f} m/s, "
                            f"stand-in {b.residual_m_s:.3f} m/s")
    return problems
