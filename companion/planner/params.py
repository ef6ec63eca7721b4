"""Planner parameters: one frozen dataclass per component, defaults here and nowhere else.

Paper defaults (Miura et al., SCP-MPPI): K = 50 samples, M = 4 control points, T = 150 steps
for SCP-MPPI and T = 150 for MPPI. The paper gives no dt, lambda, noise or SVGD step; the
defaults below were tuned on this repo's forest scenarios (tests/unit/planner).

``PlannerConfig.from_dict`` builds the whole bundle from a nested dict (mission YAML nests it
under ``planner:``); unknown keys and bad values raise ``PlannerError`` (a ``ValueError``)
naming the key, e.g. ``planner.mppi.num_samples``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

from companion.errors import PlannerError
from companion.planner.loop import LOOP_PRESETS, LoopParams

PlannerKind = Literal["mppi", "scp", "scp_svgd"]
PLANNER_KINDS = ("mppi", "scp", "scp_svgd")
DYNAMICS_MODELS = ("velocity", "acceleration", "loop")
SPLINE_BCS = ("not-a-knot", "natural", "clamped")
GRADIENTS = ("numeric", "analytic")
GOAL_METRICS = ("euclidean", "geodesic")


def _finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PlannerError(f"{name} must be a finite number, got {value!r}")


def _positive(name: str, value: float) -> None:
    _finite(name, value)
    if value <= 0:
        raise PlannerError(f"{name} must be > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    _finite(name, value)
    if value < 0:
        raise PlannerError(f"{name} must be >= 0, got {value!r}")


def _at_most(name: str, value: float, maximum: float) -> None:
    if value > maximum:
        raise PlannerError(f"{name} must be <= {maximum:g}, got {value!r}")


def _integer(name: str, value: int, minimum: int, maximum: int) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or not minimum <= value <= maximum
    ):
        raise PlannerError(
            f"{name} must be an integer from {minimum} to {maximum}, got {value!r}"
        )


def _triple(name: str, value: Any, check) -> tuple[float, float, float]:
    try:
        items = tuple(value)
    except TypeError:
        raise PlannerError(f"{name} must be 3 numbers (north, east, down), got {value!r}") from None
    if len(items) != 3:
        raise PlannerError(f"{name} must be 3 numbers (north, east, down), got {value!r}")
    for i, item in enumerate(items):
        check(f"{name}[{i}]", item)
    return tuple(float(v) for v in items)


def _choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise PlannerError(f"{name} must be one of {', '.join(choices)}; got {value!r}")


@dataclass(frozen=True)
class DynamicsParams:
    """Prediction model: what the vehicle does with a sequence of velocity setpoints.

    ``velocity``: x[t+1] = x[t] + u[t] dt (the paper's model; the vehicle reaches the commanded
    velocity at once). ``acceleration``: first-order velocity tracking
    v[t+1] = v[t] + a (u[t] - v[t]) with a = 1 - exp(-dt / tau), x[t+1] = x[t] + v[t+1] dt,
    starting from the measured velocity (the paper's suggested fix for its drift).
    ``loop`` (default): the autopilot's own velocity loop (companion/planner/loop.py), with
    ``loop`` = ``auto`` (the set fitted to the firmware the daemon finds: PX4 or ArduPilot),
    a preset name (``px4``, ``ardupilot``) or a mapping of LoopParams fields. On real PX4
    SITL a 0.3 s first-order model predicted a vehicle several times quicker than the one that
    flew, and the daemon hit a trunk (docs/results.md, real firmware).
    """

    model: str = "loop"  # the autopilot's velocity loop; acceleration: first order (tau_s)
    dt_s: float = 0.05  # T * dt = 7.5 s horizon
    horizon_steps: int = 150  # T
    tau_s: float = 0.3  # velocity time constant of the acceleration model
    loop: Any = "auto"  # auto (the fit of the autopilot found), px4, ardupilot, or a mapping

    def __post_init__(self) -> None:
        _choice("dynamics.model", self.model, DYNAMICS_MODELS)
        _positive("dynamics.dt_s", self.dt_s)
        _integer("dynamics.horizon_steps", self.horizon_steps, 1, 5000)
        _positive("dynamics.tau_s", self.tau_s)
        if isinstance(self.loop, dict):
            object.__setattr__(self, "loop", LoopParams.from_dict(self.loop))
        elif not isinstance(self.loop, LoopParams):
            _choice("dynamics.loop", self.loop, ("auto", *LOOP_PRESETS))

    def loop_params(self, autopilot: str | None = None) -> LoopParams:
        """The loop to predict with; ``auto`` takes the preset of ``autopilot`` (PX4's while
        it is not yet known)."""
        if isinstance(self.loop, LoopParams):
            return self.loop
        name = self.loop if self.loop != "auto" else autopilot
        return LOOP_PRESETS.get(name or "px4", LOOP_PRESETS["px4"])


@dataclass(frozen=True)
class CostParams:
    """Weights of the paper's cost sum_t [dx'Q dx + 0.5 u'R u + w_d / d + C(u)] plus collision.

    Q and R are diagonal (north, east, down). ``C(u) = 1 + w_v (|u| - u_max)`` when
    ``|u| > u_max``. A step with ``d <= vehicle_radius_m + safety_margin_m`` is a collision and
    adds ``collision_cost`` (far above any detour: a 20 m detour costs ~1e4). Within
    ``soft_margin_m`` beyond that distance a step costs up to ``soft_margin_weight``, falling
    quadratically to 0 at its outer edge: a margin the planner keeps where there is room and
    gives up in a gap too narrow for it (off by default; the narrow-gap profiles in
    docs/results.md). ``w_d / d`` uses
    ``max(d, min_distance_m)`` so it stays finite.

    ``goal_metric``: ``euclidean`` is the paper's dx'Q dx; ``geodesic`` (beyond the paper, the
    default; companion/planner/goal.py) replaces the north/east part by Q_h geo^2, geo the
    cost-to-go around the sensed obstacles on a grid of ``goal_grid_resolution_m`` cells
    within ``goal_grid_half_width_m`` of the vehicle. Nodes at d <= collision distance +
    ``goal_grid_margin_m`` are blocked; within ``goal_grid_clearance_width_m`` of that, a metre
    costs up to 1 + ``goal_grid_clearance_weight`` metres, so the route prefers wide gaps but
    still takes a narrow one when the detour is long. It needs equal north and east goal
    weights. Measured (docs/results.md): the paper's term leaves SCP-MPPI stuck in the
    U-pockets of forest_c; a hard 0.1 m margin closes 1.2-1.4 m gaps on random forests.

    With the ``loop`` dynamics the safety margin grows by the loop's ``drift_m_s`` times
    ``drift_margin_s`` (PX4 SIH: +0.10 m; ArduCopter: +0.01 m): the distance the position's
    unpredicted drift covers while the planner reacts. Measured (in-process daemon flights
    on the PX4-fitted stand-in, forest_a/b/c x 6 seeds): the smallest body clearance went
    from 0.136 m to 0.229 m, none below 0.2 m.
    """

    goal_weight: tuple[float, float, float] = (1.0, 1.0, 5.0)  # Q diagonal, 1/m^2; down x5
    # holds the goal altitude (with 1.0 the vehicle drifted ~0.6 m up and hovered outside
    # the 0.5 m goal sphere)
    control_weight: tuple[float, float, float] = (0.1, 0.1, 0.1)  # R diagonal, s^2/m^2
    obstacle_weight_m: float = 2.0  # w_d
    speed_max_m_s: float = 1.5  # |u_max|
    speed_weight_s_m: float = 100.0  # w_v
    vehicle_radius_m: float = 0.3
    safety_margin_m: float = 0.2
    collision_cost: float = 1.0e5  # per colliding step
    soft_margin_m: float = 0.0  # beyond the collision distance: the soft margin's width
    soft_margin_weight: float = 0.0  # its cost per step at the collision distance
    min_distance_m: float = 0.05
    goal_metric: str = "geodesic"  # cost-to-go; "euclidean": the paper's straight line
    goal_grid_half_width_m: float = 15.0  # covers the 12 m sensor range and the horizon
    goal_grid_resolution_m: float = 0.25  # 121 x 121 nodes, ~5 ms per plan() call
    goal_grid_margin_m: float = 0.0  # blocked: d <= collision distance + this
    goal_grid_clearance_weight: float = 4.0  # extra cost per metre right at the blocked edge
    goal_grid_clearance_width_m: float = 0.5  # distance over which that extra cost falls to 0
    drift_margin_s: float = 0.45  # collision distance + the loop's drift_m_s x this

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "goal_weight", _triple("cost.goal_weight", self.goal_weight, _non_negative)
        )
        object.__setattr__(
            self,
            "control_weight",
            _triple("cost.control_weight", self.control_weight, _non_negative),
        )
        _non_negative("cost.obstacle_weight_m", self.obstacle_weight_m)
        _positive("cost.speed_max_m_s", self.speed_max_m_s)
        _non_negative("cost.speed_weight_s_m", self.speed_weight_s_m)
        _non_negative("cost.vehicle_radius_m", self.vehicle_radius_m)
        _non_negative("cost.safety_margin_m", self.safety_margin_m)
        _non_negative("cost.collision_cost", self.collision_cost)
        _non_negative("cost.soft_margin_m", self.soft_margin_m)
        _at_most("cost.soft_margin_m", self.soft_margin_m, 2.0)
        _non_negative("cost.soft_margin_weight", self.soft_margin_weight)
        _positive("cost.min_distance_m", self.min_distance_m)
        _choice("cost.goal_metric", self.goal_metric, GOAL_METRICS)
        _positive("cost.goal_grid_half_width_m", self.goal_grid_half_width_m)
        _at_most("cost.goal_grid_half_width_m", self.goal_grid_half_width_m, 30.0)
        _finite("cost.goal_grid_resolution_m", self.goal_grid_resolution_m)
        if self.goal_grid_resolution_m < 0.1:  # with <= 30 m: at most 601 x 601 nodes
            raise PlannerError(
                f"cost.goal_grid_resolution_m must be >= 0.1, got {self.goal_grid_resolution_m!r}"
            )
        _at_most("cost.goal_grid_resolution_m", self.goal_grid_resolution_m, 5.0)
        _non_negative("cost.goal_grid_margin_m", self.goal_grid_margin_m)
        _non_negative("cost.goal_grid_clearance_weight", self.goal_grid_clearance_weight)
        _positive("cost.goal_grid_clearance_width_m", self.goal_grid_clearance_width_m)
        _non_negative("cost.drift_margin_s", self.drift_margin_s)
        _at_most("cost.drift_margin_s", self.drift_margin_s, 10.0)
        if self.goal_metric == "geodesic" and self.goal_weight[0] != self.goal_weight[1]:
            raise PlannerError(
                "cost.goal_weight: goal_metric geodesic needs equal north and east weights, "
                f"got {self.goal_weight!r}"
            )

    @property
    def collision_distance_m(self) -> float:
        """Distance at or below which a step counts as a collision."""
        return self.vehicle_radius_m + self.safety_margin_m


@dataclass(frozen=True)
class MppiParams:
    """Sampling and weighting shared by all three planners: w = softmax(-S / lambda).

    Beyond the paper (measured in docs/results.md, all on by default):
    ``project_samples`` scales every sampled control (point) into |u| <= u_max, so the mean's
    control points, convex combinations of samples, stay within the speed limit too (the
    spline between them may overshoot a little, which C(u) prices); without it SVGD steps near
    a trunk threw the mean to 10 m/s and the vehicle flew at the 2 m/s clamp into trunks.
    ``brake_sample`` makes the last of the K samples theta = 0 (stop; SVGD leaves it there),
    so a collision-free choice exists whenever stopping is one; it needs K >= 2.
    ``update_rate`` is the step size gamma of theta += gamma * w @ dU (1 is the paper's MPPI;
    Wagener et al. 2019, DMD-MPC): with K = 50 and near-argmin weights the full step jumps to
    one sample per planner step, and 0.3 cut the RMS jerk of the command about 4x with no loss
    of success.
    ``retreat_sample`` (off by default; measured in docs/results.md) makes the last but one
    sample the stop plus a constant ``retreat_speed_m_s`` up the distance gradient at the
    vehicle, away from the nearest sensed obstacle, so a way out exists whenever backing off
    is one: next to a trunk on a lagging loop every sample, the stop among them, can lie inside
    the collision distance, and the collision cost then picks the quickest crossing.
    """

    num_samples: int = 50  # K
    temperature: float = 300.0  # lambda, in cost units
    noise_sigma_m_s: tuple[float, float, float] = (0.5, 0.5, 0.1)  # per control (point)
    project_samples: bool = True  # each sampled control (point) into the ball |u| <= u_max
    brake_sample: bool = True  # the last of the K samples is theta = 0 (stop)
    update_rate: float = 0.3  # gamma in theta += gamma * w @ dU; 1 = the paper
    retreat_sample: bool = False  # sample K-2: the stop plus a move away from the nearest hit
    retreat_speed_m_s: float = 0.5  # m/s of the retreat sample's move away

    def __post_init__(self) -> None:
        _integer("mppi.num_samples", self.num_samples, 1, 100_000)
        _positive("mppi.temperature", self.temperature)
        _positive("mppi.retreat_speed_m_s", self.retreat_speed_m_s)
        for name in ("project_samples", "brake_sample", "retreat_sample"):
            if not isinstance(getattr(self, name), bool):
                raise PlannerError(
                    f"mppi.{name} must be true or false, got {getattr(self, name)!r}"
                )
        if self.brake_sample and self.num_samples < 2:
            raise PlannerError(
                "mppi.num_samples must be >= 2 with mppi.brake_sample (the last sample is the "
                f"stop), got {self.num_samples}"
            )
        if self.retreat_sample and (not self.brake_sample or self.num_samples < 3):
            raise PlannerError(
                "mppi.retreat_sample needs mppi.brake_sample and mppi.num_samples >= 3 (the "
                f"last two samples are the stop and the retreat), got brake_sample="
                f"{self.brake_sample}, num_samples={self.num_samples}"
            )
        _positive("mppi.update_rate", self.update_rate)
        _at_most("mppi.update_rate", self.update_rate, 1.0)
        object.__setattr__(
            self,
            "noise_sigma_m_s",
            _triple("mppi.noise_sigma_m_s", self.noise_sigma_m_s, _non_negative),
        )


@dataclass(frozen=True)
class ScpParams:
    """Sparse control points: M knots spread evenly over the horizon, cubic spline to T controls.

    ``spline_bc`` is scipy's ``CubicSpline`` ``bc_type``; the default ``not-a-knot`` (scipy's
    default) makes M = 4 a single cubic through the four knots.
    """

    num_control_points: int = 4  # M
    spline_bc: str = "not-a-knot"

    def __post_init__(self) -> None:
        _integer("scp.num_control_points", self.num_control_points, 2, 100)
        _choice("scp.spline_bc", self.spline_bc, SPLINE_BCS)


@dataclass(frozen=True)
class SvgdParams:
    """Stein variational transport of the K control-point perturbations (paper section III-B).

    ``gradient``: ``numeric`` (forward differences of step ``fd_step_m_s``, as the paper) or
    ``analytic`` (chain rule through the dynamics, the spline and the distance gradient).
    """

    iterations: int = 3  # L
    step_size: float = 0.3  # epsilon
    gradient: str = "numeric"
    fd_step_m_s: float = 0.01

    def __post_init__(self) -> None:
        _integer("svgd.iterations", self.iterations, 0, 100)
        _non_negative("svgd.step_size", self.step_size)
        _choice("svgd.gradient", self.gradient, GRADIENTS)
        _positive("svgd.fd_step_m_s", self.fd_step_m_s)


@dataclass(frozen=True)
class PlannerConfig:
    """Everything a planner needs: which one (``kind``) and each component's parameters."""

    kind: str = "scp_svgd"
    dynamics: DynamicsParams = field(default_factory=DynamicsParams)
    cost: CostParams = field(default_factory=CostParams)
    mppi: MppiParams = field(default_factory=MppiParams)
    scp: ScpParams = field(default_factory=ScpParams)
    svgd: SvgdParams = field(default_factory=SvgdParams)

    def __post_init__(self) -> None:
        _choice("kind", self.kind, PLANNER_KINDS)
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise PlannerError(f"{name} must be a {cls.__name__}")

    @classmethod
    def from_dict(cls, data: dict[str, Any], prefix: str = "planner") -> PlannerConfig:
        """Build from a nested dict such as ``{"kind": "scp", "mppi": {"num_samples": 50}}``."""
        if not isinstance(data, dict):
            raise PlannerError(f"{prefix} must be a mapping, got {type(data).__name__}")
        unknown = set(data) - {"kind", *_SECTIONS}
        if unknown:
            raise PlannerError(f"{prefix}: unknown key {prefix}.{sorted(unknown)[0]}")
        kwargs: dict[str, Any] = {}
        if "kind" in data:
            kwargs["kind"] = data["kind"]
        for name, section_cls in _SECTIONS.items():
            if name in data:
                kwargs[name] = _section_from_dict(section_cls, data[name], f"{prefix}.{name}")
        try:
            return cls(**kwargs)
        except PlannerError as exc:
            raise PlannerError(f"{prefix}.{exc}") from None

    def with_changes(self, **sections: Any) -> PlannerConfig:
        """A copy with whole sections or fields replaced, e.g. ``svgd={"iterations": 0}``."""
        changes: dict[str, Any] = {}
        for name, value in sections.items():
            if isinstance(value, dict):
                value = dataclasses.replace(getattr(self, name), **value)
            changes[name] = value
        return dataclasses.replace(self, **changes)


_SECTIONS: dict[str, type] = {
    "dynamics": DynamicsParams,
    "cost": CostParams,
    "mppi": MppiParams,
    "scp": ScpParams,
    "svgd": SvgdParams,
}


def _section_from_dict(section_cls: type, data: Any, prefix: str):
    if not isinstance(data, dict):
        raise PlannerError(f"{prefix} must be a mapping, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(section_cls)}
    unknown = set(data) - names
    if unknown:
        raise PlannerError(f"{prefix}: unknown key {prefix}.{sorted(unknown)[0]}")
    try:
        return section_cls(**data)
    except PlannerError as exc:
        section = prefix.rsplit(".", 1)[0]
        raise PlannerError(f"{section}.{exc}") from None
