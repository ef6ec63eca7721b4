"""`scp-bench peer`: our vanilla MPPI against pytorch-mppi on the identical problem, one run.

Both sides plan from ``speed.START_NED_M`` toward ``speed.GOAL_NED_M`` through the 40 exact
cylinders of ``speed.forest_cylinders`` with K samples, T steps, the velocity model
x[t+1] = x[t] + u[t] dt, our noise sigma and lambda (``MppiParams``), and the paper's cost
with its straight-line goal term (companion/planner/cost.py), written again in torch from the
planner's own ``cost_params`` (margins included). On our side the options pytorch-mppi does
not have are off: sample projection, the brake sample, and gamma < 1 (its update is gamma 1).

pytorch-mppi 0.9.1 semantics matched (pytorch_mppi/mppi.py): its running cost sees the state
after each control, (x[t+1], u[t]) for t = 0..T-1, as ours sums x_1..x_T with u_0..u_{T-1};
no terminal cost; no u_min / u_max (its box clamp; C(u) prices speed on both sides);
``noise_sigma`` is the covariance diag(sigma^2); its nominal sequence starts at zero as ours.
Left as it is: its total adds the perturbation term lambda sum_t U_t' Sigma^-1 noise_t (ours
has none, see companion/planner/mppi.py), and command() shifts its nominal sequence one step
before planning (ours shifts after plan(), outside the timing, as ``speed.time_case``).

Before any timing the costs are shown equal: the same controls (K, T, 3) go through our
rollout and scoring and through pytorch-mppi's own rollout cost (``_compute_rollout_costs``):
a seeded fan across the forest (collisions and speed excess occur) and the samples of one
plan() step (the timed code path). A float64 difference above ``COST_TOLERANCE`` stops the run
(exit 1). torch and pytorch-mppi come from the optional ``peer`` extra, never a runtime
dependency; without them the command prints how to install them and exits 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from companion.bench.speed import GOAL_NED_M, START_NED_M, forest_cylinders, time_case
from companion.errors import PlannerError
from companion.planner import (
    CylinderDistance,
    MppiPlanner,
    PlannerConfig,
    PlannerState,
    make_planner,
)
from companion.planner.cost import TrajectoryCost
from companion.planner.dynamics import PointMassDynamics

if TYPE_CHECKING:
    from pytorch_mppi import MPPI

TARGET_RATIO = 5.0  # the issue: ours at least 5x faster than pytorch-mppi
COST_TOLERANCE = 1e-9  # largest relative cost difference accepted in float64
DTYPES = ("float32", "float64")  # pytorch-mppi is timed in both; ours runs float64
INSTALL_HINT = (
    "pip install 'scp-companion[peer]' (dev checkout: .venv/bin/pip install -e '.[peer]')"
)


def missing_peer() -> str | None:
    """Why pytorch-mppi cannot run here (torch or pytorch_mppi not importable), or None."""
    for name in ("torch", "pytorch_mppi"):
        try:
            importlib.import_module(name)
        except ImportError as exc:
            return str(exc)
    return None


def peer_config(samples: int, horizon: int) -> PlannerConfig:
    """Our vanilla MPPI on the shared problem: velocity model, straight-line goal term, and
    none of the options pytorch-mppi lacks (projection, brake sample, gamma < 1)."""
    return PlannerConfig().with_changes(
        kind="mppi",
        mppi={"num_samples": samples, "project_samples": False, "brake_sample": False,
              "update_rate": 1.0},
        dynamics={"model": "velocity", "horizon_steps": horizon},
        cost={"goal_metric": "euclidean"},
    )


def peer_mppi(
    planner: MppiPlanner, cylinders: np.ndarray, goal_ned_m: np.ndarray, dtype: str
) -> MPPI:
    """pytorch-mppi's MPPI on the planner's problem in torch ``dtype`` (one of ``DTYPES``):
    the planner's K, T, dt, sigma and lambda, and its ``cost_params`` in the running cost.

    cylinders: (N, 3) [north_m, east_m, radius_m], N >= 1; goal_ned_m: (3,).
    """
    import torch
    from pytorch_mppi import MPPI

    config, p = planner.config, planner.cost_params
    T, dt = config.dynamics.horizon_steps, config.dynamics.dt_s
    tdtype = getattr(torch, dtype)

    def tensor(values) -> torch.Tensor:
        return torch.tensor(np.asarray(values, dtype=float), dtype=tdtype)

    goal, q, r = tensor(goal_ned_m), tensor(p.goal_weight), tensor(p.control_weight)
    cyl_n, cyl_e, cyl_r = tensor(cylinders).T  # (N,) each

    def dynamics(x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """x (K, 3) NED m, u (K, 3) m/s -> x (K, 3) dt later."""
        return x + u * dt

    def running_cost(x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The paper's terms of one step (K,): x = x[t+1] (K, 3), u = u[t] (K, 3)."""
        dx = x - goal
        cost = (dx * dx) @ q + 0.5 * ((u * u) @ r)
        excess = torch.linalg.vector_norm(u, dim=1) - p.speed_max_m_s
        cost = cost + torch.where(excess > 0, 1.0 + p.speed_weight_s_m * excess, 0.0)
        dn = x[:, 0:1] - cyl_n  # (K, N)
        de = x[:, 1:2] - cyl_e
        d = (torch.sqrt(dn * dn + de * de) - cyl_r).amin(dim=1)  # horizontal, to the surface
        cost = cost + p.obstacle_weight_m / torch.clamp(d, min=p.min_distance_m)
        return cost + p.collision_cost * (d <= p.collision_distance_m).to(tdtype)

    sigma = tensor(config.mppi.noise_sigma_m_s)
    return MPPI(
        dynamics,
        running_cost,
        nx=3,
        noise_sigma=torch.diag(sigma * sigma),
        num_samples=config.mppi.num_samples,
        horizon=T,
        lambda_=config.mppi.temperature,
        U_init=torch.zeros((T, 3), dtype=tdtype),
    )


def peer_rollout_costs(mppi: MPPI, state_ned_m: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    """pytorch-mppi's own rollout cost (K,) of controls ctrl (K, T, 3) m/s from state_ned_m
    (3,): its ``_compute_rollout_costs``, the total before the perturbation term, as float64."""
    import torch

    mppi.state = torch.tensor(state_ned_m, dtype=mppi.dtype)  # what command() sets first
    cost, _, _ = mppi._compute_rollout_costs(torch.tensor(ctrl, dtype=mppi.dtype))
    return cost.numpy().astype(float)


def fan_controls(K: int, T: int, config: PlannerConfig, rng: np.random.Generator) -> np.ndarray:
    """Seeded controls (K, T, 3) m/s that cross the forest: sample k holds a horizontal
    heading ~ U(0, 2 pi) at a speed ~ U(0, 2 u_max), plus N(0, sigma) noise at every step."""
    heading = rng.uniform(0.0, 2.0 * np.pi, K)
    speed = rng.uniform(0.0, 2.0 * config.cost.speed_max_m_s, K)
    base = np.stack([speed * np.cos(heading), speed * np.sin(heading), np.zeros(K)], axis=1)
    return base[:, None, :] + rng.standard_normal((K, T, 3)) * config.mppi.noise_sigma_m_s


def cost_check(config: PlannerConfig, cylinders: np.ndarray) -> list[dict]:
    """Per batch of controls: our costs against pytorch-mppi's (max relative difference, per
    dtype) and the share of samples with a collision step and with a step over u_max."""
    planner = make_planner(config, np.random.default_rng(0))
    distances = CylinderDistance(cylinders)
    p = planner.cost_params
    dynamics = PointMassDynamics(config.dynamics)
    fan = fan_controls(config.mppi.num_samples, config.dynamics.horizon_steps, config,
                       np.random.default_rng(1))
    pos = dynamics.rollout(dynamics.origin(START_NED_M, np.zeros(3)), fan)  # (K, T+1, 3)
    d, fan_cost = TrajectoryCost(p).score(pos, fan, distances, GOAL_NED_M)
    step = planner.plan(PlannerState(START_NED_M, np.zeros(3)), GOAL_NED_M, distances)
    # the controls of plan()'s samples, from their paths: x[t+1] = x[t] + u[t] dt
    plan_ctrl = np.diff(step.samples_path_ned_m, axis=1) / step.dt_s  # (K, T, 3)
    batches = (
        ("seeded fan across the forest", fan, fan_cost,
         float(np.mean(np.any(d <= p.collision_distance_m, axis=1)))),
        ("the samples of one plan() step", plan_ctrl, step.sample_costs,
         1.0 - step.collision_free_share),
    )
    peers = {dtype: peer_mppi(planner, cylinders, GOAL_NED_M, dtype) for dtype in DTYPES}
    rows = []
    for label, ctrl, ours, colliding in batches:
        speed = np.linalg.norm(ctrl, axis=-1)  # (K, T)
        row = {"batch": label, "colliding_share": colliding,
               "over_speed_share": float(np.mean(np.any(speed > p.speed_max_m_s, axis=1)))}
        for dtype, mppi in peers.items():
            theirs = peer_rollout_costs(mppi, START_NED_M, ctrl)
            row[f"{dtype}_rel_diff"] = float(np.max(np.abs(theirs - ours) / np.abs(ours)))
        rows.append(row)
    return rows


def time_peer(mppi: MPPI, state_ned_m: np.ndarray, repeats: int) -> tuple[list[float], list[float]]:
    """(wall s, thread CPU s) per warm-started command() call, ``repeats`` calls after 3
    warm-ups (as ``speed.time_case`` times ours); torch's generator seeded with 0."""
    import torch

    torch.manual_seed(0)
    state = torch.tensor(state_ned_m, dtype=mppi.dtype)
    wall, cpu = [], []
    for i in range(repeats + 3):
        t0, c0 = time.perf_counter(), time.thread_time()
        mppi.command(state)
        t1, c1 = time.perf_counter(), time.thread_time()
        if i >= 3:
            wall.append(t1 - t0)
            cpu.append(c1 - c0)
    return wall, cpu


def timing(config: PlannerConfig, cylinders: np.ndarray, repeats: int) -> dict:
    """Median ms (wall and thread CPU) per step of ours and of pytorch-mppi in each dtype, the
    ratio against its fastest dtype, and the target."""
    wall, cpu = time_case(config, CylinderDistance(cylinders), repeats)
    rows = [{"side": "ours (numpy float64)", "ms": _ms(wall), "cpu_ms": _ms(cpu)}]
    planner = make_planner(config, np.random.default_rng(0))
    for dtype in DTYPES:
        wall, cpu = time_peer(peer_mppi(planner, cylinders, GOAL_NED_M, dtype), START_NED_M,
                              repeats)
        rows.append({"side": f"pytorch-mppi {dtype}", "dtype": dtype, "ms": _ms(wall),
                     "cpu_ms": _ms(cpu)})
    # judged on thread CPU time: on a shared machine the wall time also counts the waits for
    # a core, and they fell differently on the two sides (torch's steps are longer)
    fastest = min(rows[1:], key=lambda row: row["cpu_ms"])
    ratio = fastest["cpu_ms"] / rows[0]["cpu_ms"]
    wall_ratio = min(row["ms"] for row in rows[1:]) / rows[0]["ms"]
    return {"rows": rows, "peer_dtype": fastest["dtype"], "ratio": round(ratio, 3),
            "wall_ratio": round(wall_ratio, 3), "target_ratio": TARGET_RATIO,
            "met": ratio >= TARGET_RATIO}


def _ms(seconds: list[float]) -> float:
    return round(float(np.median(seconds)) * 1e3, 3)


def format_check(result: dict) -> str:
    """The problem, the versions and the cost check as printed lines."""
    lines = [
        f"MPPI K={result['samples']} T={result['horizon']} dt={result['dt_s']} s, "
        f"{result['cylinders']} exact cylinders, velocity model, the paper's cost "
        "(straight-line goal)",
        f"pytorch-mppi {result['pytorch_mppi']} on torch {result['torch']}, "
        f"{result['torch_threads']} thread; ours numpy {result['numpy']}, 1 thread",
        "cost check: same controls in, max relative difference of pytorch-mppi's rollout cost "
        "from ours",
        f"  {'batch':34s}{'colliding':>11s}{'over u_max':>12s}{'float64':>10s}{'float32':>10s}",
    ]
    for r in result["cost_check"]:
        lines.append(f"  {r['batch']:34s}{r['colliding_share']:11.1%}{r['over_speed_share']:12.1%}"
                     f"{r['float64_rel_diff']:10.1e}{r['float32_rel_diff']:10.1e}")
    verdict = "PASS" if result["costs_equal"] else "FAIL"
    lines.append(f"  {verdict}  float64 within {COST_TOLERANCE:g} relative")
    return "\n".join(lines)


def format_timing(result: dict) -> str:
    """The timing table and the target line."""
    t = result["timing"]
    lines = [f"median of {result['repeats']} steps after 3 warm-ups, single thread:",
             f"  {'side':28s}{'ms':>9s}{'cpu ms':>9s}"]
    for r in t["rows"]:
        lines.append(f"  {r['side']:28s}{r['ms']:9.2f}{r['cpu_ms']:9.2f}")
    lines.append(f"  pytorch-mppi / ours: {t['ratio']:.2f} in thread CPU time (pytorch-mppi in "
                 f"{t['peer_dtype']}, its faster dtype here); {t['wall_ratio']:.2f} in wall time")
    lines.append(f"{'PASS' if t['met'] else 'MISS'}  MPPI K={result['samples']} "
                 f"T={result['horizon']} >= {TARGET_RATIO:g}x faster than pytorch-mppi: "
                 f"{t['ratio']:.2f}x")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, help="also write the results to this JSON file")
    parser.add_argument("--repeats", type=int, default=30, help="timed steps per side (>= 1)")
    parser.add_argument("--samples", type=int, default=1000, help="K (default 1000)")
    parser.add_argument("--horizon", type=int, default=150, help="T steps (default 150)")


def main(args: argparse.Namespace) -> int:
    if args.repeats < 1:
        print(f"scp-bench peer: --repeats must be >= 1, got {args.repeats}")
        return 2
    try:
        config = peer_config(args.samples, args.horizon)
    except PlannerError as exc:
        print(f"scp-bench peer: --samples / --horizon: {exc}")
        return 2
    missing = missing_peer()
    if missing is not None:
        print(f"scp-bench peer needs torch and pytorch-mppi ({missing}): {INSTALL_HINT}")
        return 2
    import torch

    torch.set_num_threads(1)
    cylinders = forest_cylinders()
    result = {
        "samples": args.samples,
        "horizon": args.horizon,
        "dt_s": config.dynamics.dt_s,
        "cylinders": len(cylinders),
        "repeats": args.repeats,
        "torch": torch.__version__,
        "pytorch_mppi": importlib.metadata.version("pytorch-mppi"),
        "numpy": np.__version__,
        "torch_threads": torch.get_num_threads(),
        "cost_tolerance": COST_TOLERANCE,
        "cost_check": cost_check(config, cylinders),
    }
    result["costs_equal"] = all(
        r["float64_rel_diff"] <= COST_TOLERANCE for r in result["cost_check"])
    print(format_check(result), flush=True)
    if result["costs_equal"]:
        result["timing"] = timing(config, cylinders, args.repeats)
        print(format_timing(result))
    else:
        print("scp-bench peer: the two sides do not compute the same cost; not timed")
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(result, indent=2) + "\n")
        except OSError as exc:
            print(f"scp-bench peer: cannot write {args.json}: {exc}")
            return 2
    return 0 if result["costs_equal"] else 1
