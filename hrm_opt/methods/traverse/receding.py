"""``receding``: receding-horizon re-optimisation of the path ahead while the base advances.

The paper plans once, offline, for a known scene (its section V names that as the
limitation). Here the path is re-optimised as the base moves and as the sensor reveals
the scene, with the very problem and solver of ``sqp``
(:mod:`hrm_opt.methods.traverse.path_problem`, :class:`~hrm_opt.methods.traverse.sqp.SqpSolver`):
no second formulation, its functions built once.

**What is fixed.** Under follow-the-leader tracking
(:class:`~hrm_opt.geometry.tracking.SlidingWindow`) the arm's configuration at base travel
``d_B`` depends only on the nodes up to the end of the link the tip is on, ``T_c`` with
``c = floor(d_B / L_D) + 1``. A node is *laid down*
(committed) once the tip may reach its link within the next control period, and never
moves again: the executed motion is then the follow-the-leader motion of the final path,
which is what the certifier replays.

**The window.** At a step the decision variables are the ``horizon`` nodes after the last
laid-down one (all the remaining nodes with ``horizon = 0``), and the goal fraction once
``T_k`` is among them; the nodes beyond the horizon keep their last values
(:meth:`~hrm_opt.methods.traverse.path_problem.PathOptProblem.set_window` fixes them
through the variable bounds and switches off the rows that touch no free variable, so
the QPs are only as large as the window). The window is re-optimised at every control
period, warm-started from the plan (a converged window takes one SQP iteration); with
``every_period=False`` only when the horizon slides (a node is laid down), the scene
changes or the last re-optimisation is unfinished.

**The scene.** The obstacles known at a step are the problem's scene with its
``[[events]]`` up to ``d_B`` applied (:meth:`~hrm_opt.problem.problem.Problem.scene_at`),
or what the caller passes as ``scene_update``. The layout's slots fit every scene the
problem's events lead to, so a scene change only changes parameters.

**Safety.** A step never returns a colliding command:

* the laid-down corners are checked against the scene known now (their 3DSE rows); one
  that an obstacle now reaches cannot be avoided any more, and the base stops;
* a window with no feasible solution (the SQP ends infeasible) stops the base, naming the
  binding row's obstacle;
* the commanded configurations of the next period are checked by the independent
  certifier (:class:`~hrm_opt.certify.certifier.Certifier`) against the scene known now;
* a re-optimisation that does not finish within ``step_time_limit`` leaves the plan in
  force if it clears the scene known now; if it does not (the scene changed), the base
  holds for the period (command: stay) and the next step continues from the last
  iterate (the SQP's, then IPOPT's: ``rescue``); ``max_holds`` holds in a row stop it.

The ``receding`` method runs this loop over a whole traverse, period by period, and
returns the laid-down path; like every method it is then certified, against the scene
valid at each stretch of the motion.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from hrm_opt.certify.certifier import Certifier
from hrm_opt.exceptions import BadInputError, TimeLimitReached
from hrm_opt.geometry.scene import Scene
from hrm_opt.geometry.tracking import NodePath, SlidingWindow
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.deadline import current_deadline, time_budget
from hrm_opt.methods.options import as_options
from hrm_opt.methods.registry import register_method
from hrm_opt.methods.traverse.path_problem import PathOptProblem
from hrm_opt.methods.traverse.sqp import SqpOptions, SqpSolver, resolve_qp_solvers
from hrm_opt.ranges import MAX_TIME_LIMIT, option
from hrm_opt.result import Status

__all__ = ["RecedingOptions", "Replanner", "Window", "solve_receding", "STEP_STATUSES"]

#: What a step did: ``advance`` (commands for the next period), ``hold`` (the window was
#: not solved in time: stay, try again next period), ``stop`` (no safe way on: the base
#: stops for good), ``done`` (the tip is at the path's end).
STEP_STATUSES = ("advance", "hold", "stop", "done")

#: Largest row violation of an accepted window (rows in their own units, as ``sqp``).
_FEASIBLE = 1e-4
#: Numerical failures of a solver call that a step turns into a hold or a kept plan
_SOLVER_ERRORS = (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError)


@dataclass(frozen=True)
class RecedingOptions(SqpOptions):
    """Options of the ``receding`` method and :class:`Replanner` (those of
    :class:`~hrm_opt.methods.traverse.sqp.SqpOptions` - the first plan and every window
    are solved by that SQP - and these).

    Attributes
    ----------
    horizon : int
        Nodes after the last laid-down one that a step re-optimises; 0 = all the
        remaining ones. Default 8 (an arm of hrm18); range [0, 10000].
    period : float
        Base travel of one control period [m]: a step's commands reach ``d_B + period``.
        Default 0.01; range (0, 1] m.
    step_time_limit : float
        Time cap of one window's re-optimisation [s]; reaching it holds the base for the
        period. Default 0.05; range (0, 86400] s.
    window_iterations : int
        SQP iterations of one window's re-optimisation at most. Default 25; range
        [1, 100000].
    command_samples : int
        Configurations in a step's commands (from ``d_B`` to ``d_B + period``). Default
        3; range [2, 1000].
    max_holds : int
        Consecutive holds after which the base stops for good. Default 40; range
        [1, 100000].
    rescue : bool
        When the SQP cannot solve a window (``window_iterations`` spent without a
        feasible point), IPOPT (the ``nlp`` method's solver, over the same functions) goes
        on from its last iterate, one ``rescue_time_limit`` slice per period while the
        base holds, for ``max_iterations`` IPOPT iterations in all. Default True.
    rescue_time_limit : float
        Time cap of one IPOPT slice of a rescue [s]: while the base holds, a step takes up
        to this long. Default 0.25; range (0, 86400] s.
    every_period : bool
        Re-optimise the window at every period, warm-started from the plan (a converged
        window takes one SQP iteration); a re-optimisation that does not finish leaves a
        plan that clears the scene known now in force. False: only when the scene
        changes, the window slides, or the last re-optimisation is unfinished. Default
        True.
    time_limit : float
        Wall-clock limit of the whole ``receding`` run [s] (the first plan, every step,
        the certification). Default 30; range (0, 86400] s.
    """

    horizon: int = option(8, ge=0, le=10000)
    period: float = option(0.01, gt=0.0, le=1.0, unit="m")
    step_time_limit: float = option(0.05, gt=0.0, le=MAX_TIME_LIMIT, unit="s")
    window_iterations: int = option(25, ge=1, le=100000)
    command_samples: int = option(3, ge=2, le=1000)
    max_holds: int = option(40, ge=1, le=100000)
    rescue: bool = option(True)
    rescue_time_limit: float = option(0.25, gt=0.0, le=MAX_TIME_LIMIT, unit="s")
    every_period: bool = option(True)


@dataclass
class Window:
    """What one :meth:`Replanner.step` decided.

    Attributes
    ----------
    travel : float
        Base travel ``d_B`` of the step [m].
    status : str
        One of :data:`STEP_STATUSES`.
    path : NodePath or None
        The whole path as planned now (None before a first plan exists).
    committed : int
        Nodes ``T_0 .. T_committed`` are laid down.
    free_nodes : tuple of int
        Indices ``j`` of the nodes ``T_j`` this step re-optimised (empty when it did not).
    replanned : bool
        The window was re-optimised at this step.
    travels : (M,) array
        Base travels of the commands [m] (``[d_B]`` when the base holds or stops).
    commands : (M, nq) array or None
        Joint commands for the next period [rad, m] (the current configuration when
        the base holds or stops).
    solve_time_s : float
        Time of the window's re-optimisation [s] (0 when there was none).
    step_time_s : float
        Time of the whole step [s]: scene update, re-optimisation, commands and their
        check.
    iterations : int
        SQP iterations of the re-optimisation.
    message : str
    blocking : str
        The obstacle that stopped the base ("" otherwise).
    clearance_m : float
        The certifier's smallest clearance over the commands [m].
    scene_changed : bool
        The scene known at this step differs from the previous step's.
    """

    travel: float
    status: str
    path: NodePath | None
    committed: int = 0
    free_nodes: tuple = ()
    replanned: bool = False
    travels: np.ndarray = field(default_factory=lambda: np.zeros(0))
    commands: np.ndarray | None = None
    solve_time_s: float = 0.0
    step_time_s: float = 0.0
    iterations: int = 0
    message: str = ""
    blocking: str = ""
    clearance_m: float = math.nan
    scene_changed: bool = False


def _layout_scenes(problem) -> list:
    """The scenes a problem's events lead to (each after one more event)."""
    return [problem.scene_at(e.at_travel) for e in problem.events]


class Replanner:
    """Receding-horizon re-optimisation of a traverse (see the module docstring).

    The first plan is made on construction: the warm start of ``options.warm_start`` and
    a full SQP solve on the scene known at ``d_B = 0``. Then call :meth:`step` once per
    control period with the base's travel.

    Parameters
    ----------
    problem : Problem
        A traverse.
    options : RecedingOptions or dict, optional
    seed : int
        Seed of the warm start's reference planner.

    Raises
    ------
    BadInputError
        Not a traverse, or bad options.

    Examples
    --------
    >>> rp = Replanner(problem)                                   # doctest: +SKIP
    >>> d = 0.0
    >>> while (w := rp.step(d)).status in ("advance", "hold"):   # doctest: +SKIP
    ...     send(w.commands)
    ...     d = w.travels[-1]
    """

    def __init__(self, problem, options=None, seed: int = 0):
        from hrm_opt.methods.warm_start import initial_path

        if problem.task.kind != "traverse":
            raise BadInputError(
                f"the receding replanner plans traverses, not {problem.task.kind} tasks",
                field="task.kind",
            )
        self.problem = problem
        self.options = opts = as_options(RecedingOptions, options, "methods.receding")
        resolve_qp_solvers(opts)  # an unknown QP backend fails here, before any work
        self.robot = problem.robot
        self.L = float(self.robot.link_length)
        self.travel = 0.0
        self.windows: list[Window] = []
        self._events_applied = 0
        self._cert: tuple = (None, None)  # (scene, its certifier)
        self._stopped: Window | None = None
        self._pending = None  # the last iterate of a window stopped by its time cap
        self._stale = False  # the plan does not fit the scene or window yet
        self._resume = None  # the SQP's state when its time cap stopped it
        self._rescuing = False  # IPOPT has taken over the window from the SQP
        self._feasible: bool | None = True  # the plan clears the scene (None: not known)
        self._lam = None  # IPOPT's multipliers and rows between slices
        self._ipopt_solvers: dict = {}
        self._holds = 0
        self._sqp_iterations = 0  # SQP iterations spent on the window so far
        self._by_ipopt = False  # the plan is IPOPT's (a rescue)
        t0 = time.perf_counter()
        self.timings: dict = {}
        initial, ref, timings, error = initial_path(problem, opts.warm_start, seed)
        self.timings.update({k: v for k, v in timings.items() if isinstance(v, int | float)})
        self.reference_curve = ref
        if initial is None:
            self.path = None
            self._stop(0.0, f"no first plan: no reference: {error}")
            return
        self.reference = initial
        self.scene = problem.scene_at(0.0)
        self._events_applied = sum(1 for e in problem.events if e.at_travel <= 0.0)
        scenes = _layout_scenes(problem)
        path_opts = opts.path_options()
        tb = time.perf_counter()
        self.po = po = PathOptProblem(
            problem, initial, path_opts, scene=self.scene, layout_scenes=scenes
        )
        self.solver = SqpSolver(po)
        if opts.rescue:  # IPOPT's functions, loaded (or built) now rather than mid-traverse
            for name in ("g", "jac_g", "hess_lag"):
                po.form.function(name)
        self.timings["build_s"] = time.perf_counter() - tb
        self.k = po.k
        ts = time.perf_counter()
        out = self.solver.solve(po.x_from_path(initial), initial, opts)
        self.timings["first_plan_s"] = time.perf_counter() - ts
        self.x = out["x"]
        self.committed = 0
        viol = po.violations(out["x"], out["p"])
        if viol.max(initial=0.0) > _FEASIBLE:
            self.path = None
            name = self._blocking(out["x"], out["p"])
            self._stop(0.0, f"no feasible first plan: {po.binding(out['x'], out['p'])}", name)
        else:
            self.path = po.path_from_x(self.x)
        self.timings["setup_s"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ helpers
    def _stop(self, d: float, message: str, blocking: str = "") -> Window:
        w = Window(d, "stop", getattr(self, "path", None), getattr(self, "committed", 0),
                   message=message, blocking=blocking)  # fmt: skip
        self._stopped = w
        return w

    def _blocking(self, x, p) -> str:
        """The obstacle of the most violated (else the tightest) clearance row ("" if
        none is a clearance row)."""
        po = self.po
        g = np.asarray(po.g_fn(x, p)).reshape(-1)
        rows = po.row_mask if po.row_mask is not None else np.ones(po.n_g, bool)
        best, name = np.inf, ""
        for grp in po.groups:
            if grp.name != "clearance" or not rows[grp.start]:
                continue
            v = float(g[grp.start])
            if v < best:
                if grp.kind == "mesh":
                    src = po._point_source.get(grp.corner)
                    j = int(src[0]) if src is not None and len(src) else -1
                else:
                    j = po.slot_obstacle(grp)
                if j >= 0:
                    best, name = v, po.scene.obstacles[j].name
        return name

    def _certifier(self) -> Certifier:
        """The independent certifier of the scene known now (made once per scene)."""
        scene, cert = self._cert
        if scene is not self.scene:
            cert = Certifier(self.problem, obstacles=self.scene.obstacles)
            self._cert = (self.scene, cert)
        return cert

    def _committed_at(self, d: float) -> int:
        """Nodes laid down once the base may travel to ``d`` [m] (the link index of
        :meth:`SlidingWindow.nodes_at <hrm_opt.geometry.tracking.SlidingWindow.nodes_at>`,
        with its rounding, plus one)."""
        return int(min(self.k, math.floor(d / self.L + 1e-12) + 1))

    def _update_scene(self, d: float, scene_update) -> bool:
        """Apply the problem's events up to ``d`` (or ``scene_update``); True if the
        scene changed."""
        problem = self.problem
        if scene_update is not None:
            if isinstance(scene_update, Scene):
                self.scene = scene_update
            else:
                obstacles = {o.name: o for o in self.scene.obstacles}
                for e in scene_update:
                    if e.action == "remove":
                        obstacles.pop(e.name, None)
                    else:
                        obstacles[e.name] = e.obstacle
                self.scene = Scene(list(obstacles.values()))
            changed = True
        else:
            n = sum(1 for e in problem.events if e.at_travel <= d)
            changed = n > self._events_applied
            if changed:
                self.scene = problem.scene_at(d)
            self._events_applied = n
        if changed:
            if not self.po.fits(self.scene):  # a type the layout has no rows for: new ones
                po = PathOptProblem(problem, self.reference, self.po.options, scene=self.scene)
                self.po, self.solver = po, SqpSolver(po)
            else:
                self.po.set_scene(self.scene)
        return changed

    def _laid_down_ok(self, x) -> tuple[bool, str]:
        """Whether the laid-down corners (all of whose nodes are fixed) clear the scene
        known now, by their 3DSE rows; else the obstacle that reaches one."""
        po = self.po
        if self.committed < 1:
            return True, ""
        saved = po.row_mask, po.base_keep, po.lbx, po.ubx
        po.set_window(None, None, False)
        p = po.parameters(x, self.reference)
        active = po.active_rows(x)  # every row near an obstacle, not just a window's
        po.row_mask, po.base_keep, po.lbx, po.ubx = saved
        g = np.asarray(po.g_fn(x, p)).reshape(-1)
        for grp in po.groups:
            if grp.name != "clearance" or not active[grp.start]:
                continue
            nodes, _ = po._row_nodes(grp, 0)
            if max(nodes) > self.committed:
                continue
            if g[grp.start] < -_FEASIBLE:
                j = po.slot_obstacle(grp)
                if grp.kind == "mesh":
                    src = po._point_source.get(grp.corner)
                    j = int(src[0]) if src is not None and len(src) else -1
                return False, po.scene.obstacles[j].name if j >= 0 else ""
        return True, ""

    def _tracking(self, path: NodePath) -> SlidingWindow:
        """The follow-the-leader tracking of ``path`` (made once per planned path)."""
        if getattr(self, "_track", (None,))[0] is not path:
            self._track = (path, SlidingWindow(self.robot, path))
        return self._track[1]

    def _commands(self, d: float, path: NodePath, hold: bool):
        """Travels and configurations of the next period (or the current one)."""
        window = self._tracking(path)
        end = window.travel_max
        if hold or d >= end - 1e-12:
            ds = np.array([min(d, end)])
        else:
            ds = np.linspace(d, min(end, d + self.options.period), self.options.command_samples)
        return ds, window.configurations(ds)

    # ------------------------------------------------------------------ the step
    def step(self, d_B: float, scene_update=None) -> Window:
        """One control period: take in the scene, re-optimise the window if needed,
        return the commands.

        Parameters
        ----------
        d_B : float
            Base travel now [m]; never less than at the previous step.
        scene_update : Scene or sequence of SceneEvent, optional
            What the sensor knows now: the whole scene, or events to apply to the
            current one. Default: the problem's own ``[[events]]`` up to ``d_B``.

        Returns
        -------
        Window
            Never raises for an infeasible window or a time cap: those are ``stop``
            and ``hold`` with a message.

        Raises
        ------
        BadInputError
            ``d_B`` is not finite, negative, or less than at the previous step.
        """
        t0 = time.perf_counter()
        d = float(d_B)
        if not math.isfinite(d) or d < 0.0 or d < self.travel - 1e-12:
            raise BadInputError(
                f"base travel must be finite and not below the last step's "
                f"{self.travel:.4f} m, got {d_B!r}",
                field="d_B",
            )
        self.travel = d
        if self._stopped is not None:
            w = dataclasses.replace(self._stopped, travel=d, step_time_s=0.0)
            return self._record(w, t0)
        opts = self.options
        changed = self._update_scene(d, scene_update)
        committed = self._committed_at(d + opts.period)
        slid = committed > self.committed
        self.committed = max(self.committed, committed)
        window = Window(d, "advance", self.path, self.committed, scene_changed=changed)
        if changed:
            ok, name = self._laid_down_ok(self.x)
            if not ok:
                return self._record(self._stop(
                    d, f"stopped at d_B = {d:.4f} m: {name} reaches the laid-down path", name
                ), t0)  # fmt: skip
        if changed or slid:  # the window's rows change: does the plan still clear them?
            self._feasible = None
            self._resume = None  # another problem: the SQP starts afresh
        # every period: unless IPOPT made the plan (the SQP's pieces keep the soft
        # minimum's bias on top of its rows, so it would spend the period re-proving it)
        periodic = opts.every_period and not self._by_ipopt
        if changed or slid or self._stale or periodic:
            if changed or slid:  # a new window: the SQP first again
                self._rescuing, self._lam, self._sqp_iterations = False, None, 0
            result = self._reoptimise(d, window)
            if result is not None:
                return self._record(result, t0)
        ds, qs = self._commands(d, self.path, hold=False)
        cert = self._certifier().check(qs, at=ds)
        window.travels, window.commands = ds, qs
        window.clearance_m = float(cert.min_clearance_m)
        if not cert.passed:
            reason = "; ".join(cert.failures)
            name = str(cert.clearance_obstacle or "")
            why = f"stopped at d_B = {d:.4f} m: commands would fail the certifier: {reason}"
            return self._record(self._stop(d, why, name), t0)
        if ds[-1] >= self._tracking(self.path).travel_max - 1e-12 and len(ds) == 1:
            window.status = "done"
            window.message = "the tip is at the path's end"
        self._holds = 0
        return self._record(window, t0)

    def _reoptimise(self, d: float, window: Window) -> Window | None:
        """Re-optimise the window in place; a hold or stop window when it fails.

        The SQP first; if it cannot solve the window (iteration cap or infeasible) and
        ``rescue`` is on, IPOPT goes on from the SQP's last iterate in the following
        periods (one slice of ``step_time_limit`` each, warm-started from its own
        iterate and multipliers) while the base holds."""
        po, opts = self.po, self.options
        first = max(self.committed, po.prefix) + 1
        last = self.k if opts.horizon <= 0 else min(self.k, first + opts.horizon - 1)
        free = tuple(range(first, last + 1))
        if not free:  # everything is laid down
            return None
        x0 = self.x if self._pending is None else self._pending
        po.set_window(x0, free, free_fraction=last == self.k)
        window.free_nodes, window.replanned = free, True
        span = f"T_{free[0]}..T_{free[-1]}"
        if self._feasible is None:  # after a scene change: does the plan still clear it?
            p = po.parameters(self.x, self.reference)
            self._feasible = bool(po.violations(self.x, p, po.row_mask).max(initial=0.0)
                                  <= _FEASIBLE)  # fmt: skip
            self._stale = not self._feasible
        if self._rescuing:
            return self._ipopt_slice(d, window, x0, span)
        wopts = dataclasses.replace(opts, max_iterations=opts.window_iterations)
        ts = time.perf_counter()
        timed_out = False
        try:
            with time_budget(opts.step_time_limit):
                out = self.solver.solve(x0, self.reference, wopts, resume=self._resume)
        except TimeLimitReached:
            timed_out, out = True, None
            # go on from here next period, with the solver's penalty and trust radius
            self._pending, self._resume = self.solver.last_x, self.solver.last_state
        except _SOLVER_ERRORS as exc:  # a numerical failure: a result, not a crash
            window.solve_time_s = time.perf_counter() - ts
            self._pending, self._resume = None, None
            if self._feasible:
                return self._keep(window, f"SQP failed on window {span} ({exc})")
            if opts.rescue:
                return self._start_rescue(d, window, x0, span, f"failed ({exc})")
            return self._hold(d, window, f"SQP failed on window {span} ({exc})")
        window.solve_time_s = time.perf_counter() - ts
        if timed_out and self._feasible:
            window.iterations = self._resume["iterations"]
            return self._keep(window, f"window {span} not re-optimised within "
                                      f"{opts.step_time_limit * 1e3:.0f} ms")  # fmt: skip
        if timed_out:
            self._sqp_iterations += self._resume["iterations"]
            window.iterations = self._resume["iterations"]
            if opts.rescue and self._sqp_iterations >= opts.window_iterations:
                return self._start_rescue(d, window, self._pending, span,
                                          f"{self._sqp_iterations} iterations")  # fmt: skip
            return self._hold(
                d, window, f"window not solved within {opts.step_time_limit * 1e3:.0f} ms"
            )
        x, p = out["x"], out["p"]
        window.iterations = int(out["iterations"])
        self._sqp_iterations += window.iterations
        if self._violation(x, p, out["active"]) <= _FEASIBLE:
            return self._accept(window, x, f"window {span} re-optimised: {out['message']}")
        capped = out.get("converged") is False and "infeasible" not in out["message"]
        if self._feasible:
            return self._keep(window, f"SQP: {out['message']} on window {span}")
        if opts.rescue:
            return self._start_rescue(d, window, x, span, out["message"])
        if capped:
            self._pending = x  # iteration cap: go on from here next period
            self._resume = self.solver.last_state
            return self._hold(d, window, f"window not solved in {out['iterations']} iterations")
        name = self._blocking(x, p)
        return self._stop(
            d, f"stopped at d_B = {d:.4f} m: no feasible window {span} "
               f"({out['message']}); binding: {po.binding(x, p, po.row_mask)}", name,
        )  # fmt: skip

    def _start_rescue(self, d: float, window: Window, x, span: str, why: str) -> Window:
        """The SQP gave up on the window: IPOPT goes on from ``x`` in the next periods.

        What blocks the SQP's iterate is kept for the message of a stop: on an infeasible
        window IPOPT's own iterate wanders (it may squeeze past other obstacles)."""
        self._pending, self._resume, self._rescuing, self._lam = x, None, True, None
        self._rescue_iterations = 0
        p = self.po.parameters(x, self.reference)
        self._sqp_binding = (self._blocking(x, p), self.po.binding(x, p, self.po.row_mask))
        return self._hold(d, window, f"SQP: {why} on window {span}; IPOPT goes on")

    def _violation(self, x, p, active) -> float:
        """Largest violation of the window's rows at ``x`` (the SQP's own rows: base rows
        scaled to metres, and every clearance piece of the rows in force)."""
        rows = self.solver._rows(x, p, active)
        return max(float(np.abs(rows.ge).max(initial=0.0)),
                   float((-rows.gi).max(initial=0.0)))  # fmt: skip

    def _keep(self, window: Window, message: str) -> None:
        """The re-optimisation did not finish but the plan clears the scene known now:
        it stands (the base goes on), and the next period starts from it again."""
        self._pending, self._resume, self._stale = None, None, False
        window.message = f"{message}; the plan stands (it clears the scene known now)"
        return None

    def _accept(self, window: Window, x, message: str) -> None:
        if self.path is None or not np.array_equal(x, self.x):  # else: the same plan
            self.path = self.po.path_from_x(x)
        self.x, self._pending, self._stale, self._resume = x, None, False, None
        self._rescuing, self._lam, self._feasible = False, None, True
        self._sqp_iterations, self._by_ipopt = 0, False
        window.path, window.message = self.path, message
        return None

    def _ipopt(self, warm: bool):
        """IPOPT over the path problem's functions (those of ``nlp``), made once per
        path problem: a call stops at ``step_time_limit`` with its current iterate."""
        po = self.po
        if self._ipopt_solvers.get("po") is not po:
            self._ipopt_solvers = {"po": po}
        key = "warm" if warm else "cold"
        solver = self._ipopt_solvers.get(key)
        if solver is None:
            ipopt = {
                "print_level": 0,
                "sb": "yes",
                "max_iter": int(self.options.max_iterations),
                "tol": 1e-6,
                "constr_viol_tol": 1e-6,
                "mu_strategy": "adaptive",
                "max_wall_time": float(self.options.rescue_time_limit),
            }
            if warm:
                ipopt.update(
                    warm_start_init_point="yes",
                    mu_init=1e-4,
                    warm_start_bound_push=1e-6,
                    warm_start_mult_bound_push=1e-6,
                )
            solver = self._ipopt_solvers[key] = po.form.nlp_solver(ipopt, {})
        return solver

    def _ipopt_slice(self, d: float, window: Window, x0, span: str) -> Window | None:
        """One slice of the IPOPT rescue of a window (see :meth:`_reoptimise`)."""
        po = self.po
        ts = time.perf_counter()
        p = po.parameters(x0, self.reference)
        active = po.active_rows(x0)
        if self._lam is not None and len(self._lam[2]) == len(active):
            active |= self._lam[2]
        lbg, ubg = po.bounds(active)
        args = {"x0": x0, "p": p, "lbx": po.lbx, "ubx": po.ubx, "lbg": lbg, "ubg": ubg}
        warm = self._lam is not None
        if warm:
            args.update(lam_g0=self._lam[0], lam_x0=self._lam[1])
        solver = self._ipopt(warm)
        try:
            sol = solver(**args)
        except _SOLVER_ERRORS as exc:  # a numerical failure: a result, not a crash
            window.solve_time_s = time.perf_counter() - ts
            self._lam = None
            return self._hold(d, window, f"IPOPT failed on window {span} ({exc})")
        st = solver.stats()
        status = str(st.get("return_status", "unknown"))
        x = np.asarray(sol["x"]).reshape(-1)
        window.iterations = int(st.get("iter_count", 0))
        window.solve_time_s = time.perf_counter() - ts
        if not np.all(np.isfinite(x)):
            x = x0
        p = po.parameters(x, self.reference)
        active |= po.active_rows(x)
        self._lam = (np.asarray(sol["lam_g"]).reshape(-1), np.asarray(sol["lam_x"]).reshape(-1),
                     active)  # fmt: skip
        self._pending = x
        self._rescue_iterations += window.iterations
        viol = po.violations(x, p, po.row_mask)
        if viol.max(initial=0.0) <= _FEASIBLE and st.get("success", False):
            self._accept(window, x, f"window {span} re-optimised by IPOPT: {status}")
            self._by_ipopt = True
            return None
        more = self._rescue_iterations < self.options.max_iterations
        if more and (status == "Maximum_WallTime_Exceeded" or st.get("success", False)):
            # not there yet (or solved before the refreshed rows): the next slice goes on
            return self._hold(d, window, f"IPOPT: {status} on window {span}")
        if status == "Maximum_WallTime_Exceeded" or not more:
            status = f"{self._rescue_iterations} iterations, {status}"
        name, binding = self._sqp_binding
        return self._stop(
            d, f"stopped at d_B = {d:.4f} m: no feasible window {span} (SQP, then IPOPT: "
               f"{status}); binding at the SQP's iterate: {binding}", name,
        )  # fmt: skip

    def _hold(self, d: float, window: Window, message: str) -> Window:
        self._holds += 1
        self._stale = True  # the next period goes on with the window
        ds, qs = self._commands(d, self.path, hold=True)
        window.status, window.message = "hold", message
        window.travels, window.commands = ds, qs
        if self._holds >= self.options.max_holds:
            name, binding = "", ""
            if self._pending is not None:  # what the last iterate still violates
                po = self.po
                p = po.parameters(self._pending, self.reference)
                name = self._blocking(self._pending, p)
                binding = f"; binding: {po.binding(self._pending, p, po.row_mask)}"
            return self._stop(d, f"stopped at d_B = {d:.4f} m: {message}, {self._holds} periods "
                                 f"in a row{binding}", name)  # fmt: skip
        return window

    def _record(self, w: Window, t0: float) -> Window:
        if w.status == "stop" and (w.commands is None or not len(w.travels)):
            if self.path is not None:
                try:
                    w.travels, w.commands = self._commands(w.travel, self.path, hold=True)
                except BadInputError:
                    pass
        if w.status in ("hold", "stop") and w.commands is not None and len(w.travels):
            # staying put is a command too: the certifier checks it against the scene now
            cert = self._certifier().check(w.commands, at=w.travels)
            w.clearance_m = float(cert.min_clearance_m)
            if not cert.passed:
                reason = "; ".join(cert.failures)
                if w.status == "hold":
                    w = self._stop(w.travel, f"stopped at d_B = {w.travel:.4f} m: the arm where "
                                             f"it stands fails the certifier: {reason}",
                                   str(cert.clearance_obstacle or ""))  # fmt: skip
                    w.travels, w.commands = self._commands(w.travel, self.path, hold=True)
                    w.clearance_m = float(cert.min_clearance_m)
                else:
                    w.message += f" (where it stands: {reason})"
        w.step_time_s = time.perf_counter() - t0
        self.windows.append(w)
        return w

    def run(self, d_B: float = 0.0) -> list[Window]:
        """Step from ``d_B`` [m] period by period, each step at the travel the previous
        one's commands reach, until the base stops or the tip is at the path's end (the
        problem's own events apply); returns the windows of these steps."""
        windows = []
        d = float(d_B)
        while True:
            current_deadline().check("running the receding-horizon loop")
            w = self.step(d)
            windows.append(w)
            if w.status in ("stop", "done"):
                return windows
            d = float(w.travels[-1])

    # ------------------------------------------------------------------ summary
    def statistics(self) -> dict:
        """Counts and times of the steps so far (times in seconds)."""
        solves = np.array([w.solve_time_s for w in self.windows if w.replanned])
        steps = np.array([w.step_time_s for w in self.windows])
        out = {
            "steps": len(self.windows),
            "replans": int(len(solves)),
            "holds": sum(w.status == "hold" for w in self.windows),
            "window_iterations": sum(w.iterations for w in self.windows),
            "reoptimisation_total_s": float(solves.sum()) if len(solves) else 0.0,
        }
        if len(solves):
            out["reoptimisation_median_s"] = float(np.median(solves))
            out["reoptimisation_p99_s"] = float(np.percentile(solves, 99))
            out["reoptimisation_max_s"] = float(solves.max())
        if len(steps):
            out["step_median_s"] = float(np.median(steps))
            out["step_max_s"] = float(steps.max())
        return out


def solve_receding(problem, options=None, seed: int = 0) -> PathPlan:
    """Run a :class:`Replanner` over the whole traverse, period by period, and return the
    laid-down path (certified afterwards like every method's, against the scene valid at
    each stretch). A stop is ``INFEASIBLE`` with the step's message and the blocking
    obstacle in ``stats``."""
    opts = as_options(RecedingOptions, options, "methods.receding")
    t0 = time.perf_counter()
    with time_budget(opts.time_limit):
        try:
            rp = Replanner(problem, opts, seed)
            w = rp.run()[-1]
        except TimeLimitReached as exc:
            return PathPlan(None, Status.FAILED, f"receding: {exc}",
                            solve_time_s=time.perf_counter() - t0,
                            stats={"time_limit_s": exc.limit_s,
                                   "time_limit_phase": exc.phase})  # fmt: skip
    stats = {**rp.statistics(), "horizon": opts.horizon, "period_m": opts.period}
    timings = dict(rp.timings)
    timings["solve_s"] = time.perf_counter() - t0 - timings.get("build_s", 0.0)
    if w.status == "stop":
        stats.update(stopped_at_m=w.travel, blocking=w.blocking)
        return PathPlan(None, Status.INFEASIBLE, f"receding: {w.message}",
                        solve_time_s=timings["solve_s"], reference=rp.reference_curve,
                        timings=timings, stats=stats)  # fmt: skip
    msg = (f"receding: {stats['steps']} steps, {stats['replans']} windows re-optimised"
           f" ({stats['reoptimisation_total_s'] * 1e3:.0f} ms in all)")  # fmt: skip
    return PathPlan(rp.path, Status.SUCCESS, msg, solve_time_s=timings["solve_s"],
                    reference=rp.reference_curve, timings=timings, stats=stats)  # fmt: skip


register_method(
    "receding",
    "traverse",
    RecedingOptions,
    solve_receding,
    color="#bcbd22",
    summary="receding-horizon re-optimisation of the path ahead as the base advances and "
    "the scene changes (the sqp problem and solver)",
)
