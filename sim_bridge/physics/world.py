"""Forest worlds: vertical cylinders of infinite height, a start and a goal.

World YAML (exactly these keys; anything else is a WorldError naming the file and key)::

    name: forest_b
    cylinders:               # [north_m, east_m, radius_m]
      - [4.0, 0.5, 0.75]
    start: [0.0, 0.0, 1.5]   # [north_m, east_m, altitude_m], altitude positive up
    goal:  [18.0, 0.0, 1.5]

Presets: ``load_world("forest_b")`` reads ``forest_b.yaml`` from the first of

1. the directory named by the environment variable ``SCP_SIM_WORLDS_DIR``;
2. ``configs/worlds`` next to the ``sim_bridge`` package (a source checkout or an editable
   install, which is how the repo is used).

A non-editable install does not carry ``configs/``: set ``SCP_SIM_WORLDS_DIR`` or pass a path.

Random forests are made by :mod:`sim_bridge.physics.forest`, which builds on this module.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

WORLD_KEYS = ("name", "cylinders", "start", "goal")
WORLDS_DIR_ENV = "SCP_SIM_WORLDS_DIR"
PACKAGE_WORLDS_DIR = Path(__file__).resolve().parents[2] / "configs" / "worlds"
# Where a non-editable install puts the presets (pyproject data-files).
INSTALLED_WORLDS_DIR = Path(sys.prefix) / "share" / "scp-companion" / "worlds"


class WorldError(ValueError):
    """A world file or World value is invalid; the message names the file and key."""


@dataclass(frozen=True, eq=False)
class World:
    """Vertical cylinders plus start and goal.

    cylinders: (N, 3) [north_m, east_m, radius_m]; start, goal: (3,) [north_m, east_m, alt_m]
    with altitude positive up. Arrays are stored read-only.
    """

    name: str
    cylinders: np.ndarray
    start: np.ndarray
    goal: np.ndarray

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise WorldError("name: must be a non-empty string")
        cyl = _float_array(self.cylinders, "cylinders")
        if cyl.size == 0:
            cyl = cyl.reshape(0, 3)
        if cyl.ndim != 2 or cyl.shape[1] != 3:
            raise WorldError(f"cylinders: expected shape (N, 3), got {cyl.shape}")
        bad = ~np.isfinite(cyl).all(axis=1)
        if bad.any():
            raise WorldError(f"cylinders[{int(np.argmax(bad))}]: values must be finite")
        nonpos = cyl[:, 2] <= 0.0
        if nonpos.any():
            i = int(np.argmax(nonpos))
            raise WorldError(f"cylinders[{i}]: radius_m must be > 0, got {cyl[i, 2]}")
        for key in ("start", "goal"):
            p = _float_array(getattr(self, key), key)
            if p.shape != (3,):
                raise WorldError(
                    f"{key}: expected [north_m, east_m, altitude_m], got shape {p.shape}"
                )
            if not np.isfinite(p).all():
                raise WorldError(f"{key}: values must be finite, got {p.tolist()}")
            p.setflags(write=False)
            object.__setattr__(self, key, p)
        cyl.setflags(write=False)
        object.__setattr__(self, "cylinders", cyl)
        for key in ("start", "goal"):
            c = float(self.clearance_m(getattr(self, key)[:2]))
            if c <= 0.0:
                raise WorldError(f"{key}: lies inside a cylinder (surface distance {c:.3f} m)")

    @property
    def start_ned_m(self) -> np.ndarray:
        """Start in local NED: (3,) [north_m, east_m, down_m] with down = -altitude."""
        return np.array([self.start[0], self.start[1], -self.start[2]])

    @property
    def goal_ned_m(self) -> np.ndarray:
        """Goal in local NED: (3,) [north_m, east_m, down_m]."""
        return np.array([self.goal[0], self.goal[1], -self.goal[2]])

    def clearance_m(self, pos_ne_m: np.ndarray) -> np.ndarray:
        """Distance from horizontal points to the nearest cylinder surface (negative inside).

        pos_ne_m: (..., 2) -> (...); np.inf where the world has no cylinders.
        """
        p = np.asarray(pos_ne_m, dtype=float)
        if p.shape[-1:] != (2,):
            raise ValueError(f"pos_ne_m: expected shape (..., 2), got {p.shape}")
        if len(self.cylinders) == 0:
            return np.full(p.shape[:-1], np.inf)
        diff = p[..., None, :] - self.cylinders[:, :2]  # (..., N, 2)
        return (np.linalg.norm(diff, axis=-1) - self.cylinders[:, 2]).min(axis=-1)

    def segment_clearance_m(self, a_ne_m: np.ndarray, b_ne_m: np.ndarray) -> float:
        """Smallest surface distance along the straight segment a -> b (both (2,))."""
        a = np.asarray(a_ne_m, dtype=float)
        b = np.asarray(b_ne_m, dtype=float)
        if len(self.cylinders) == 0:
            return math.inf
        ab = b - a
        denom = float(ab @ ab)
        c = self.cylinders[:, :2]  # (N, 2)
        # s: (N,) position of the closest point along the segment, 0 at a, 1 at b
        s = np.zeros(len(c)) if denom == 0.0 else np.clip((c - a) @ ab / denom, 0.0, 1.0)
        closest = a + s[:, None] * ab  # (N, 2)
        return float((np.linalg.norm(c - closest, axis=1) - self.cylinders[:, 2]).min())

    def to_dict(self) -> dict[str, Any]:
        """The YAML schema as plain Python (lists of floats)."""
        return {
            "name": self.name,
            "cylinders": [[float(v) for v in row] for row in self.cylinders],
            "start": [float(v) for v in self.start],
            "goal": [float(v) for v in self.goal],
        }


def _float_array(value: Any, key: str) -> np.ndarray:
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorldError(f"{key}: expected numbers, got {value!r}") from exc


def worlds_dirs() -> list[Path]:
    """Directories searched for preset names, in order."""
    dirs = []
    env = os.environ.get(WORLDS_DIR_ENV)
    if env:
        dirs.append(Path(env))
    dirs.append(PACKAGE_WORLDS_DIR)
    dirs.append(INSTALLED_WORLDS_DIR)
    return dirs


def preset_names() -> list[str]:
    """Names of the presets found in :func:`worlds_dirs`."""
    names: set[str] = set()
    for d in worlds_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def resolve_world_path(name_or_path: str | os.PathLike) -> Path:
    """A path as given if it exists or looks like a file name, else the preset file."""
    text = os.fspath(name_or_path)
    path = Path(text)
    if path.exists() or path.suffix in (".yaml", ".yml") or os.sep in text or "/" in text:
        return path
    for d in worlds_dirs():
        candidate = d / f"{text}.yaml"
        if candidate.is_file():
            return candidate
    raise WorldError(
        f"{text}: no such world file or preset (presets: {', '.join(preset_names()) or 'none'};"
        f" searched {', '.join(str(d) for d in worlds_dirs())})"
    )


def load_world(name_or_path: str | os.PathLike) -> World:
    """Load a world from a preset name ("forest_b") or a YAML path; WorldError if invalid."""
    path = resolve_world_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise WorldError(f"{path}: cannot read world file: {exc.strerror or exc}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        pos = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise WorldError(f"{path}: invalid YAML{pos}: {problem}") from exc
    return world_from_dict(data, source=str(path))


def world_from_dict(data: Any, source: str = "<dict>") -> World:
    """Build a World from the YAML schema, rejecting missing, extra or mistyped keys."""
    if not isinstance(data, dict):
        raise WorldError(f"{source}: expected a mapping with keys {', '.join(WORLD_KEYS)}")
    for key in data:
        if key not in WORLD_KEYS:
            raise WorldError(
                f"{source}: unknown key {key!r} (allowed: {', '.join(WORLD_KEYS)})"
            )
    for key in WORLD_KEYS:
        if key not in data:
            raise WorldError(f"{source}: missing key {key!r}")
    name = data["name"]
    if not isinstance(name, str):
        raise WorldError(f"{source}: name: expected a string, got {name!r}")
    cylinders = data["cylinders"]
    if cylinders is None:
        cylinders = []
    if not isinstance(cylinders, list):
        raise WorldError(f"{source}: cylinders: expected a list of [north_m, east_m, radius_m]")
    for i, row in enumerate(cylinders):
        _check_numbers(row, 3, f"{source}: cylinders[{i}]")
    _check_numbers(data["start"], 3, f"{source}: start")
    _check_numbers(data["goal"], 3, f"{source}: goal")
    try:
        return World(
            name=name,
            cylinders=np.array(cylinders, dtype=float).reshape(-1, 3),
            start=np.array(data["start"], dtype=float),
            goal=np.array(data["goal"], dtype=float),
        )
    except WorldError as exc:
        raise WorldError(f"{source}: {exc}") from exc


def _check_numbers(value: Any, n: int, where: str) -> None:
    if not isinstance(value, list) or len(value) != n:
        raise WorldError(f"{where}: expected a list of {n} numbers, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise WorldError(f"{where}: expected numbers, got {v!r}")
        if not math.isfinite(v):
            raise WorldError(f"{where}: values must be finite, got {v!r}")


def save_world(world: World, path: str | os.PathLike) -> Path:
    """Write the world in the YAML schema (one cylinder per line); returns the path."""
    out = Path(path)
    d = world.to_dict()
    lines = [f"name: {yaml.safe_dump(d['name'], default_flow_style=True).splitlines()[0]}"]
    lines.append("cylinders:              # [north_m, east_m, radius_m]" if d["cylinders"]
                 else "cylinders: []")
    lines += [f"  - [{_fmt(r[0])}, {_fmt(r[1])}, {_fmt(r[2])}]" for r in d["cylinders"]]
    lines.append(f"start: [{', '.join(_fmt(v) for v in d['start'])}]"
                 "   # [north_m, east_m, altitude_m], altitude positive up")
    lines.append(f"goal: [{', '.join(_fmt(v) for v in d['goal'])}]")
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out


def _fmt(v: float) -> str:
    # Always a decimal point and never an exponent: YAML 1.1 reads "1e-05" as a string.
    s = f"{float(v):.4f}".rstrip("0")
    return s + "0" if s.endswith(".") else s
