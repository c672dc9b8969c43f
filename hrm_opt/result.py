"""Results of a method: status, message, path, samples, metrics, stats, certificate.

Every method returns a :class:`Result`; ``status == Status.SUCCESS`` only when the
independent certifier passed the motion. ``to_json`` gives the documented JSON form
(``problem``, ``method``, ``status``, ``message``, ``path_length_m``, ``min_clearance_m``,
``max_bend_deg``, ``solve_time_s``, ``nodes``, ``q``, ...).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

from hrm_opt._files import atomic_write_text

__all__ = ["Status", "Result", "PointOutcome"]


class Status(str, Enum):
    """Outcome of a solve."""

    SUCCESS = "success"  #: certified: collision-free, within limits, goal reached
    COLLISION = "collision"  #: the certifier found a penetration (or clearance < margin)
    INFEASIBLE = "infeasible"  #: limits violated, goal missed, or no path exists
    FAILED = "failed"  #: the method gave up (iteration limit, solver failure)
    ERROR = "error"  #: an unexpected error (a bug or a crash), with its message

    def __str__(self) -> str:
        return self.value


def _clean(x):
    """JSON-safe copy: arrays to lists, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, np.generic):
        return _clean(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Enum):
        return x.value
    return x


@dataclass
class PointOutcome:
    """The outcome at one point of a multi-point task (a scan point, a reach target).

    Attributes
    ----------
    index : int
    status : Status
        ``SUCCESS`` when solved within tolerance (and, for a reach target, certified
        clear by the margin), else ``FAILED``, ``COLLISION``, ``INFEASIBLE`` (ruled out
        before any solve) or ``ERROR``.
    message : str
    position_error_m : float
        Tip position error [m] (NaN when not solved).
    axis_error_deg : float
        Camera-axis error [deg] (NaN when not solved or without orientation).
    iterations : int
    time_s : float
        Solve time of the point [s].
    clearance_m : float
        Certified smallest clearance of the point's configuration [m] (NaN when not
        solved or not measured per point; ``inf`` without obstacles).
    clearance_link, clearance_obstacle : str
        The closest pair of that clearance: robot geometry and obstacle.
    """

    index: int
    status: Status
    message: str = ""
    position_error_m: float = float("nan")
    axis_error_deg: float = float("nan")
    iterations: int = 0
    time_s: float = 0.0
    clearance_m: float = float("nan")
    clearance_link: str = ""
    clearance_obstacle: str = ""

    @property
    def success(self) -> bool:
        return self.status == Status.SUCCESS

    def to_dict(self) -> dict:
        return _clean({**self.__dict__, "status": self.status.value})

    @classmethod
    def from_dict(cls, d: dict) -> PointOutcome:
        num = {
            k: float("nan") if d.get(k) is None else float(d[k])
            for k in ("position_error_m", "axis_error_deg", "clearance_m")
        }
        return cls(
            int(d["index"]),
            Status(d["status"]),
            d.get("message", ""),
            **num,
            iterations=int(d.get("iterations", 0)),
            time_s=float(d.get("time_s", 0.0)),
            clearance_link=str(d.get("clearance_link", "")),
            clearance_obstacle=str(d.get("clearance_obstacle", "")),
        )


@dataclass
class Result:
    """What a method returns.

    Attributes
    ----------
    problem : str
        Problem name.
    method : str
        Method name.
    status : Status
    message : str
        Human-readable outcome (why it failed, which constraint binds, ...).
    nodes : (k+1, 3) array or None
        The planned node path ``T_0 .. T_k`` [m] (traverses).
    goal_fraction : float
        Where on the last link the tip stops (see :class:`~hrm_opt.geometry.tracking.NodePath`).
    d : (M,) array or None
        Base travels of the samples [m] (traverses) or sample indices (scans).
    q : (M, nq) array or None
        The sampled configurations.
    path_length_m : float
        Length of the tip's path [m].
    min_clearance_m : float
        Certified smallest clearance [m].
    max_bend_deg : float
        Certified largest bend [deg].
    solve_time_s : float
        Time the method took, excluding reference planning and certification [s].
    timings : dict
        Named durations [s] (``reference_s``, ``solve_s``, ``certify_s``, ``build_s``, ...).
    stats : dict
        Solver statistics (iterations, QP count, constraint violation, ...).
    metrics : dict
        Further figures (free volumes, deviations, ...).
    certificate : dict or None
        The certifier's verdict (:meth:`Certificate.to_dict`).
    seed : int
    points : list of PointOutcome
        Per-point outcomes of a scan, per-target outcomes of a reach (empty for a
        traverse).
    """

    problem: str
    method: str
    status: Status
    message: str = ""
    nodes: np.ndarray | None = None
    goal_fraction: float = 1.0
    d: np.ndarray | None = None
    q: np.ndarray | None = None
    path_length_m: float = float("nan")
    min_clearance_m: float = float("nan")
    max_bend_deg: float = float("nan")
    solve_time_s: float = 0.0
    timings: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    certificate: dict | None = None
    seed: int = 0
    reference: np.ndarray | None = None
    timing: dict | None = None
    points: list = field(default_factory=list)

    @property
    def success(self) -> bool:
        """True only when the certifier passed the motion."""
        return self.status == Status.SUCCESS

    def to_dict(self, include_samples: bool = True) -> dict:
        """JSON-ready dictionary (arrays as lists, non-finite numbers as null)."""
        out = {
            "problem": self.problem,
            "method": self.method,
            "status": self.status.value,
            "message": self.message,
            "seed": self.seed,
            "path_length_m": self.path_length_m,
            "min_clearance_m": self.min_clearance_m,
            "max_bend_deg": self.max_bend_deg,
            "solve_time_s": self.solve_time_s,
            "timings": self.timings,
            "stats": self.stats,
            "metrics": self.metrics,
            "certificate": self.certificate,
            "goal_fraction": self.goal_fraction,
            "nodes": self.nodes,
        }
        if self.timing is not None:
            out["timing"] = self.timing
        if self.points:
            out["points"] = [p.to_dict() for p in self.points]
        if include_samples:
            out["d"] = self.d
            out["q"] = self.q
            out["reference"] = self.reference
        return _clean(out)

    def to_json(self, include_samples: bool = True, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(include_samples), indent=indent)

    def save(self, path: str | Path) -> None:
        """Write the JSON result (atomically: a temporary file renamed into place, removed
        if the write fails)."""
        atomic_write_text(path, self.to_json())

    @classmethod
    def from_dict(cls, d: dict) -> Result:
        """Rebuild a result from :meth:`to_dict` output (e.g. a saved JSON file)."""

        def arr(x):
            return None if x is None else np.asarray(x, dtype=float)

        def num(x):
            return float("nan") if x is None else float(x)

        return cls(
            problem=d["problem"],
            method=d["method"],
            status=Status(d["status"]),
            message=d.get("message", ""),
            nodes=arr(d.get("nodes")),
            goal_fraction=float(d.get("goal_fraction", 1.0)),
            d=arr(d.get("d")),
            q=arr(d.get("q")),
            path_length_m=num(d.get("path_length_m")),
            min_clearance_m=num(d.get("min_clearance_m")),
            max_bend_deg=num(d.get("max_bend_deg")),
            solve_time_s=float(d.get("solve_time_s", 0.0)),
            timings=d.get("timings", {}),
            timing=d.get("timing"),
            stats=d.get("stats", {}),
            metrics=d.get("metrics", {}),
            certificate=d.get("certificate"),
            seed=int(d.get("seed", 0)),
            reference=arr(d.get("reference")),
            points=[PointOutcome.from_dict(p) for p in d.get("points") or []],
        )

    def summary_line(self) -> str:
        return (
            f"{self.method:<10} {self.status.value:<10} clearance "
            f"{_mm(self.min_clearance_m)} length {_mm(self.path_length_m)} "
            f"bend {self.max_bend_deg:6.2f} deg  time {self.solve_time_s * 1000:8.1f} ms"
        )


def _mm(x: float) -> str:
    return f"{x * 1000:8.2f} mm" if math.isfinite(x) else "      n/a"
