"""The ``hrm-opt`` command line.

Exit status: 0 success, 1 a solve (or check) that did not succeed, 2 bad input.
User mistakes print one line on stderr and never a traceback. Library code does
not print; this module decides what the user sees.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import statistics
import sys
import threading
import time
from collections.abc import Callable

from hrm_opt._version import __version__
from hrm_opt.apps import outputs
from hrm_opt.apps.batch import cli as _batch
from hrm_opt.exceptions import BadInputError
from hrm_opt.ranges import SEED_MAX

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        # "argument --seed: must be ..." reads as the library's errors do:
        # "hrm-opt: error: field '--seed': must be ..." (the subcommand named in front)
        m = re.match(r"argument ([^:]+): (.*)", message, re.S)
        if m:
            name = m.group(1).split("/")[-1]
            message = f"field {name!r}: {m.group(2)}"
        raise _UsageError(f"hrm-opt: error: {message} ({self.prog})")


def _finite(kind: str, positive: bool = False, nonneg: bool = False) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if positive and value <= 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
        if nonneg and value < 0:
            raise argparse.ArgumentTypeError(f"must not be negative, got {text!r}")
        return value

    parse.__name__ = kind
    return parse


def _seed(text: str) -> int:
    """A ``--seed``: an integer in ``0 .. 2**32 - 1``."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 0 <= value <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be in 0 .. {SEED_MAX} (2**32 - 1), got {text}")
    return value


# ---------------------------------------------------------------- model info
def _cmd_model_info(args) -> int:
    from hrm_opt.robot.model import HRM

    robot = HRM.from_urdf(args.urdf)
    info = robot.info()
    if args.json:
        print(json.dumps(info, indent=2))
        return EXIT_OK
    print(f"model        {info['name']}  ({info['source']})")
    n_uj = info["universal_joints"]
    platform = f" (2 platform + 2 x {n_uj} arm)" if info["platform"] else ""
    print(f"DOF          {info['dof']}{platform}")
    print(f"univ. joints {info['universal_joints']}")
    ll = info["link_length_m"]
    ll_text = f"{ll * 1000:.2f} mm" if isinstance(ll, float) else ", ".join(f"{x:.4f}" for x in ll)
    print(f"link length  {ll_text}")
    print(f"link radius  {info['link_radius_m'] * 1000:.2f} mm")
    print(f"arm length   {info['arm_length_m'] * 1000:.2f} mm")
    bends = sorted(set(info["max_bend_deg"]))
    print(f"max bend     {', '.join(f'{b:.1f}' for b in bends)} deg")
    print("joint limits")
    for name, (lo, hi) in info["joint_limits"].items():
        if name.startswith("base_travel"):
            print(f"  {name:<12} [{lo:+.3f}, {hi:+.3f}] m")
        else:
            print(f"  {name:<12} [{math.degrees(lo):+.1f}, {math.degrees(hi):+.1f}] deg")
    tip = info["tip_at_zero_m"]
    print(f"tip at q=0   ({tip[0]:.4f}, {tip[1]:.4f}, {tip[2]:.4f}) m")
    return EXIT_OK


def _cmd_model_write(args) -> int:
    from hrm_opt.robot.urdf import write_default_models

    outputs.check_folder(args.folder, "folder")
    for path in write_default_models(args.folder):
        print(path)
    return EXIT_OK


def _cmd_model_generate(args) -> int:
    from hrm_opt._files import atomic_write_text
    from hrm_opt.robot.urdf import HRMSpec, PlatformSpec, hrm_urdf

    if args.output != "-":
        outputs.check_writable(args.output, "--output")
    try:
        spec = HRMSpec(
            name=args.name,
            n_joints=args.joints,
            link_length=args.link_length,
            link_radius=args.link_radius,
            joint_limit_deg=args.joint_limit_deg,
            platform=PlatformSpec() if args.platform else None,
        )
    except BadInputError as exc:  # name the option the user typed
        option = {"n_joints": "--joints"}.get(exc.field, f"--{(exc.field or '').replace('_', '-')}")
        raise BadInputError(exc.reason, field=option) from None
    text = hrm_urdf(spec)
    if args.output == "-":
        sys.stdout.write(text)
        return EXIT_OK
    saved = outputs.save_and_tell(args.output, "--output", lambda p: atomic_write_text(p, text))
    return EXIT_OK if saved.ok else EXIT_FAILED


# ---------------------------------------------------------------- solve
def _cmd_solve(args) -> int:
    from hrm_opt.methods import available_methods, solve
    from hrm_opt.problem.problem import load_problem

    known = available_methods("all")
    if args.method not in known:
        raise BadInputError(
            f"unknown method {args.method!r}; valid: {', '.join(known)} (`hrm-opt methods`)",
            field="--method",
        )
    outputs.check_outputs({"--json": args.json, "--csv": args.csv, "--npz": args.npz})
    problem = load_problem(args.problem)
    options = problem.method_options(args.method)
    if args.qp_solver:
        if args.method != "sqp":
            raise BadInputError("only the sqp method takes a QP solver", field="--qp-solver")
        options["qp_solver"] = args.qp_solver
    if args.timing is False and (args.csv or args.npz or args.rate is not None):
        raise BadInputError("--csv, --npz and --rate need --timing", field="--timing")
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        raise BadInputError(f"must be a positive number of Hz, got {args.rate}", field="--rate")
    with _BuildLog():
        result = solve(problem, args.method, seed=args.seed, options=options)
    timed = None
    if args.timing and problem.task.kind == "reach":
        raise BadInputError("a reach result is one configuration per target, not a motion "
                            "to time", field="--timing")  # fmt: skip
    if args.timing and result.success:
        from hrm_opt.timing.parametrize import TimingOptions, time_parametrize

        timed = time_parametrize(problem, result, TimingOptions(rate=args.rate or 100.0))
        result.timing = timed.summary()
    cert = result.certificate or {}
    print(f"problem      {problem.name}  ({problem.source})")
    print(f"method       {result.method}  (seed {result.seed})")
    print(f"status       {result.status.value}")
    print(f"message      {result.message}")
    scan = problem.task.kind == "scan"
    if problem.task.kind == "reach":
        _print_reach(result)
    elif scan:
        _print_scan(result)
    elif result.nodes is not None:
        print(f"path length  {_mm(result.path_length_m)}  ({len(result.nodes) - 1} links)")
    events = getattr(problem, "events", ())
    replanned = "replans" in result.stats  # the receding method re-plans as they come
    if events:  # certified against the scene valid at each base travel
        told = "; ".join(f"{e.action} {e.name} at d_B = {e.at_travel:.3f} m" for e in events)
        how = "re-planned as they came" if replanned else "planned on the scene at the start"
        print(f"scene events {told}  ({how}; certified against the scene valid at each base "
              "travel)")  # fmt: skip
    if replanned:
        st = result.stats
        line = (f"windows      {st['replans']} of {st['steps']} steps re-optimised, "
                f"{1e3 * st['reoptimisation_total_s']:.0f} ms in all")  # fmt: skip
        if st.get("reoptimisation_median_s") is not None:
            line += (f"; per window median {1e3 * st['reoptimisation_median_s']:.1f} ms, "
                     f"p99 {1e3 * st['reoptimisation_p99_s']:.1f} ms")  # fmt: skip
        print(line + f"; {st['holds']} holds")
        if st.get("blocking"):
            print(f"stopped      at d_B = {st['stopped_at_m']:.3f} m, blocked by {st['blocking']}")
    if cert and problem.task.kind != "reach":
        where = ""
        if cert.get("clearance_link"):
            at = cert.get("clearance_at")
            at_text = f"scan point {at:.1f}" if scan else f"d_B = {at:.3f} m"
            link, obstacle = cert.get("clearance_link"), cert.get("clearance_obstacle")
            where = f"  ({link} vs {obstacle} at {at_text})"
        print(f"clearance    {_mm(result.min_clearance_m)}{where}")
        print(
            f"max bend     {result.max_bend_deg:.2f} deg (limit {cert.get('bend_limit_deg'):.1f})"
        )
        if not scan:  # the goal's tip error and the deviation from the reference
            print(f"tip error    {_mm(cert.get('tip_error_m'))}")
            print(f"deviation    {_mm(cert.get('deviation_m'))}")
    print(f"time         {format_timings(result.timings)}")
    if scan and result.stats.get("points"):
        per_ik = result.timings.get("per_point_median_s", math.nan)
        per_cert = result.timings.get("certify_s", math.nan) / result.stats["points"]
        line = f"per point    IK {per_ik * 1000:.2f} ms (median) + certify {per_cert * 1000:.2f} ms"
        checks = result.timings.get("collision_checks_s")
        if checks is not None and result.timings.get("solve_s"):
            share = checks / result.timings["solve_s"]
            line += f"; {share:.0%} of the IK time is its 3DSE collision checks"
        print(line)
    saved: list[outputs.SavedOutput] = []
    if timed is not None:
        state = timed.message if timed.success else f"{timed.status}: {timed.message}"
        print(f"timing       {state}")
        if timed.success:
            peaks = ", ".join(f"{k} {v:.3f}" for k, v in timed.utilisation.items())
            print(f"peak use     {peaks}")
            if args.csv:
                saved.append(outputs.save_and_tell(
                    args.csv, "--csv", lambda p: timed.save_csv(p, problem.robot), ".csv"
                ))  # fmt: skip
                _say("csv", saved[-1])
            if args.npz:
                saved.append(outputs.save_and_tell(args.npz, "--npz", timed.save_npz, ".npz"))
                _say("npz", saved[-1])
    if args.json:
        saved.append(outputs.save_and_tell(args.json, "--json", result.save, ".json"))
        _say("result", saved[-1])
    if not all(s.ok for s in saved):
        return EXIT_FAILED
    return EXIT_OK if result.success else EXIT_FAILED


def _print_scan(result) -> None:
    """What a scan did: points reached, the errors, the joint motion."""
    st, m = result.stats, result.metrics or {}
    n, solved = st.get("points", 0), st.get("solved_points", 0)
    print(f"scan path    {_mm(result.path_length_m)} of camera path, {n} points, "
          f"{solved} reached")  # fmt: skip
    if "position_error_max_m" in m:
        print(f"tip error    max {m['position_error_max_m'] * 1000:.3f} mm, median "
              f"{m['position_error_median_m'] * 1000:.4f} mm")  # fmt: skip
    if "axis_error_max_deg" in m:
        print(f"axis error   max {m['axis_error_max_deg']:.3f} deg, median "
              f"{m['axis_error_median_deg']:.4f} deg")  # fmt: skip
    if "joint_motion_rad" in m:
        print(f"joint motion {m['joint_motion_rad']:.3f} rad in all, confined joints "
              f"{m['joint_motion_confined_rad']:.3f} rad")  # fmt: skip


def _print_reach(result) -> None:
    """The per-target table of a reach result and the count reached."""
    points = result.points
    margin = (result.metrics or {}).get("margin_m", math.nan)
    print(f"{'target':>6}  {'status':<10}  {'tip error':>10}  {'clearance':>10}  {'time':>8}  "
          "closest")  # fmt: skip
    for p in points:
        tip = f"{p.position_error_m * 1000:7.3f} mm" if math.isfinite(p.position_error_m) else "-"
        clear = f"{p.clearance_m * 1000:7.2f} mm" if math.isfinite(p.clearance_m) else "-"
        if p.clearance_m == math.inf:
            clear = "free"
        ms = f"{p.time_s * 1000:5.0f} ms" if p.time_s > 0 else "-"
        pair = f"{p.clearance_link} / {p.clearance_obstacle}" if p.clearance_obstacle else ""
        if not p.success:
            pair = p.message
        print(f"{p.index:>6}  {p.status.value:<10}  {tip:>10}  {clear:>10}  {ms:>8}  {pair}")
    reached = sum(p.success for p in points)
    print(f"reached {reached} / {len(points)} targets (margin {margin * 1000:.1f} mm kept)")
    if math.isfinite(result.min_clearance_m):
        print(f"clearance    {_mm(result.min_clearance_m)}  (smallest over the reached targets)")
    ok = [p for p in points if p.success]
    if ok:
        tip = max(p.position_error_m for p in ok)
        line = f"tip error    max {tip * 1000:.3f} mm"
        axes = [p.axis_error_deg for p in ok if math.isfinite(p.axis_error_deg)]
        if axes and max(axes) > 0:
            line += f"; axis error max {max(axes):.3f} deg"
        print(line + " (over the reached targets)")
    times = [p.time_s for p in points if p.time_s > 0]
    if times:
        per_cert = result.timings.get("certify_s", math.nan) / max(len(points), 1)
        print(f"per target   IK {statistics.median(times) * 1000:.2f} ms (median) + certify "
              f"{per_cert * 1000:.2f} ms")  # fmt: skip


def _say(label: str, saved: outputs.SavedOutput, width: int = 12) -> None:
    """The line naming a written output (where it is, if it could be written)."""
    if saved.path is not None:
        note = "" if saved.ok else "  (fallback, see the error above)"
        print(f"{label:<{width}} {saved.path}{note}")


#: The phases of a result's timings, in the order they happen, with their labels.
PHASES = (
    ("build_s", "build"),
    ("reference_s", "reference"),
    ("warm_start_s", "warm start"),
    ("seeds_s", "restart seeds"),
    ("solve_s", "solve"),
    ("certify_s", "certify"),
)


def format_timings(timings: dict) -> str:
    """``"total 812 ms = build 0 ms + reference 52 ms + ... + certify 85 ms"``: every
    phase apart, in milliseconds (``build 0 ms (cached)`` when nothing was built)."""
    parts = []
    for key, label in PHASES:
        v = timings.get(key)
        if isinstance(v, int | float):
            if key == "seeds_s" and v == 0:
                continue  # drawn in an earlier run of the same solver, or never needed
            text = f"{label} {v * 1000:.0f} ms"
            if key == "build_s" and v == 0:
                text += " (cached)"
            parts.append(text)
    total = timings.get("total_s")
    head = f"total {total * 1000:.0f} ms = " if isinstance(total, int | float) else ""
    return head + " + ".join(parts)


class _BuildLog(logging.Handler):
    """While a command runs: the library's build announcements (logger ``hrm_opt.cache``,
    level INFO) as lines on stderr, and on a terminal a phase line with the elapsed
    seconds once a build has taken 2 s."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.phase, self.t_phase = "", time.perf_counter()
        self.stop = threading.Event()
        self.tty = sys.stderr.isatty()

    def __enter__(self):
        log = logging.getLogger("hrm_opt.cache")
        self.saved_level = log.level
        log.addHandler(self)
        log.setLevel(logging.INFO)
        if self.tty:
            threading.Thread(target=self._spin, daemon=True).start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        log = logging.getLogger("hrm_opt.cache")
        log.removeHandler(self)
        log.setLevel(self.saved_level)
        if self.tty:
            print("\r\033[K", end="", file=sys.stderr, flush=True)

    def emit(self, record):
        msg = record.getMessage()
        print(("\r\033[K" if self.tty else "") + msg, file=sys.stderr, flush=True)
        self.phase = (
            msg[len("building ") :].split(" (first use")[0] if msg.startswith("building") else ""
        )
        self.t_phase = time.perf_counter()

    def _spin(self):
        while not self.stop.wait(0.5):
            dt = time.perf_counter() - self.t_phase
            if dt >= 2.0 and self.phase:
                print(f"\r\033[K  building {self.phase} ... {dt:.0f} s", end="",
                      file=sys.stderr, flush=True)  # fmt: skip


# ---------------------------------------------------------------- cache
def _cmd_cache(args) -> int:
    from hrm_opt.cache import cache_info, clear_cache

    if args.cache_command == "clear":
        n = clear_cache()
        info = cache_info()
        where = info.folder if info.folder is not None else "(the cache is off)"
        print(f"removed      {n} entries from {where}")
        return EXIT_OK
    info = cache_info()
    if info.folder is None:
        print("cache        off (HRM_OPT_CACHE=off)")
        return EXIT_OK
    state = "" if info.folder.is_dir() else "  (does not exist yet)"
    print(f"folder       {info.folder}{state}")
    print(f"entries      {info.entries}")
    print(f"size         {info.size_bytes / 1e6:.1f} MB")
    return EXIT_OK


# ---------------------------------------------------------------- problems, methods
def _cmd_problems(args) -> int:
    from hrm_opt.problem.shipped import shipped_problems

    rows = shipped_problems()
    if args.json:
        print(json.dumps([{"name": p.name, "kind": p.kind, "description": p.description}
                          for p in rows], indent=2))  # fmt: skip
        return EXIT_OK
    width = max(len(p.name) for p in rows)
    for p in rows:
        print(f"{p.name:<{width}}  {p.kind:<8}  {p.description}")
    return EXIT_OK


def _cmd_methods(args) -> int:
    from hrm_opt.methods import registered_methods

    rows = registered_methods()
    if args.json:
        keys = ("name", "kind", "summary", "color", "module")
        print(json.dumps([{k: getattr(m, k) for k in keys} for m in rows], indent=2))
        return EXIT_OK
    for m in rows:
        print(f"{m.name:<10} {m.kind:<8}  {m.summary}")
    return EXIT_OK


# ---------------------------------------------------------------- bench
def _cmd_bench(args) -> int:
    import json

    from hrm_opt.apps.bench import DEFAULT_SECTIONS, SECTIONS, format_report, run_benchmarks

    sections = DEFAULT_SECTIONS if not args.only else tuple(args.only.split(","))
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        raise BadInputError(
            f"unknown section {bad[0]!r} (known: {', '.join(SECTIONS)})", field="--only"
        )
    if args.peer and "reach" not in sections:
        raise BadInputError("peers run in the reach section; add --only reach", field="--peer")
    if args.protocol and "table_iii" not in sections:
        raise BadInputError(
            "the protocol is the table_iii section's; add --only table_iii", field="--protocol"
        )
    outputs.check_outputs({"--json": args.json})

    def progress(section):
        if not args.json_only:
            print(f"running {section} ...", file=sys.stderr, flush=True)

    protocols = None if not args.protocol else (args.protocol,)
    report = run_benchmarks(
        sections, quick=args.quick, progress=progress, peers=args.peer, protocols=protocols
    )
    if not args.json_only:
        print(format_report(report))
    if args.json:
        from hrm_opt._files import atomic_write_text

        text = json.dumps(report, indent=1)
        saved = outputs.save_and_tell(
            args.json, "--json", lambda p: atomic_write_text(p, text), ".json"
        )
        if not saved.ok:
            return EXIT_FAILED
    return EXIT_OK


# ---------------------------------------------------------------- view
def _cmd_view(args) -> int:
    import time

    from hrm_opt.problem.problem import load_problem
    from hrm_opt.result import Result

    outputs.check_outputs({"--html": args.html})
    problem = load_problem(args.problem)
    results = []
    for f in args.result or []:
        try:
            with open(f) as fh:
                results.append(Result.from_dict(json.load(fh)))
        except FileNotFoundError:
            raise BadInputError("result file not found", source=f) from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise BadInputError(f"not a hrm-opt JSON result ({exc})", source=f) from None
        if results[-1].problem != problem.name:
            raise BadInputError(
                f"is a result of problem {results[-1].problem!r}, not of {problem.name!r}",
                source=f,
            )
    timed = None
    if args.animate and problem.task.kind != "reach":  # reach: steps through its targets
        ok = [r for r in results if r.success]
        if not ok:
            raise BadInputError("needs a successful --result to animate", field="--animate")
        from hrm_opt.timing.parametrize import time_parametrize

        timed = time_parametrize(problem, ok[0])
    import signal

    from hrm_opt.apps.viewer import view_results

    def _end(signum, frame):  # SIGTERM (e.g. `timeout`) ends the server as Ctrl-C does
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _end)
    envelopes = None
    if args.envelopes:
        envelopes = [m.strip() for m in args.envelopes.split(",") if m.strip()]
        missing = [m for m in envelopes if m not in {r.method for r in results}]
        if missing:
            raise BadInputError(
                f"no --result of method {missing[0]!r} to draw the 3DSE of", field="--3dse"
            )
    view = view_results(problem, results, timed=timed, envelopes=envelopes)
    try:
        if args.html:
            saved = outputs.save_and_tell(args.html, "--html", view.save_html, ".html")
            if saved.path is not None:
                size = saved.path.stat().st_size
                print(f"html         {saved.path}  ({size / 1024:.0f} KiB, opens without a server)")
            return EXIT_OK if saved.ok else EXIT_FAILED
        print(f"meshcat      {view.url}")
        if args.no_wait:
            return EXIT_OK
        print("press Ctrl-C to stop the server")
        while True:  # the server lives as long as this command
            time.sleep(3600)
    except KeyboardInterrupt:
        return EXIT_OK
    finally:
        view.close()
        signal.signal(signal.SIGTERM, previous)


# ---------------------------------------------------------------- envelope
def _cmd_envelope(args) -> int:
    from hrm_opt.geometry.envelope import ALPHA_MAX
    from hrm_opt.geometry.pipeline import summarize

    outputs.check_outputs(
        {"--json": args.json, "--plot": args.plot}, formats={"--plot": outputs.PLOT_FORMATS}
    )
    if not (0.0 <= args.alpha_deg <= math.degrees(ALPHA_MAX)):
        raise BadInputError(
            f"must be in [0, {math.degrees(ALPHA_MAX):.0f}] deg, got {args.alpha_deg:g}",
            field="--alpha-deg",
        )
    alpha = math.radians(args.alpha_deg)
    try:
        s = summarize(alpha, args.link_length, args.link_radius)
    except BadInputError as exc:  # the library names its parameter; the user typed an option
        option = f"--{(exc.field or 'link-length').replace('_', '-')}"
        raise BadInputError(exc.reason, field=option) from None
    out = {
        "alpha_deg": args.alpha_deg,
        "link_length_m": s.link_length,
        "link_radius_m": s.link_radius,
        "L_H_m": s.deviation,
        "centreline_area_m2": s.centreline_area,
        "area_m2": s.area,
        "volume_m3": s.volume,
        "pipeline_radius_m": s.pipeline_radius,
        "pipeline_area_m2": s.pipeline_area,
        "pipeline_volume_m3": s.pipeline_volume,
        "pipeline_over_3dse_area": s.pipeline_area / s.area if s.area > 0 else None,
    }
    print(
        f"corner        alpha {args.alpha_deg:g} deg, L_D {s.link_length * 1000:.2f} mm, "
        f"d_w {s.link_radius * 1000:.2f} mm"
    )
    print(f"L_H           {s.deviation * 1000:.3f} mm")
    print(
        f"3DSE          area {s.area * 1e4:.3f} cm^2 in the corner plane, volume "
        f"{s.volume * 1e6:.2f} cm^3"
    )
    print(
        f"pipeline      radius {s.pipeline_radius * 1000:.3f} mm, area "
        f"{s.pipeline_area * 1e4:.3f} cm^2, volume {s.pipeline_volume * 1e6:.2f} cm^3"
    )
    if out["pipeline_over_3dse_area"]:
        print(f"ratio         pipeline / 3DSE area = {out['pipeline_over_3dse_area']:.3f}")
    saved: list[outputs.SavedOutput] = []
    if args.json:
        from hrm_opt._files import atomic_write_text

        text = json.dumps(out, indent=2)
        saved.append(outputs.save_and_tell(
            args.json, "--json", lambda p: atomic_write_text(p, text), ".json"
        ))  # fmt: skip
        _say("json", saved[-1], 13)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from hrm_opt.apps.plots import plot_envelope, save_figure

        fig, ax = plt.subplots(figsize=(6, 5))
        plot_envelope(alpha, s.link_length, s.link_radius, ax=ax, show_pipeline=True,
                      scale=1000.0, legend=True)  # fmt: skip
        ax.set_title(
            f"3DSE of a corner: alpha = {args.alpha_deg:g} deg, L_D = {s.link_length * 1e3:g} mm, "
            f"d_w = {s.link_radius * 1e3:g} mm", fontsize=9,
        )  # fmt: skip
        saved.append(outputs.save_and_tell(
            args.plot, "--plot", lambda p: save_figure(fig, p, dpi=120, bbox_inches="tight"),
            ".png",
        ))  # fmt: skip
        plt.close(fig)
        _say("plot", saved[-1], 13)
    return EXIT_OK if all(s.ok for s in saved) else EXIT_FAILED


def _mm(x) -> str:
    if x is None or not isinstance(x, int | float) or not math.isfinite(x):
        return "n/a"
    return f"{x * 1000:.2f} mm"


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return EXIT_BAD_INPUT


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hrm-opt`` (subcommands register themselves here)."""
    parser = _Parser(
        prog="hrm-opt",
        description="Motion planning and optimisation for hyper-redundant manipulators.",
    )
    parser.add_argument("--version", action="version", version=f"hrm-opt {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    model = sub.add_parser("model", help="inspect robot models")
    model_sub = model.add_subparsers(dest="model_command", parser_class=_Parser)
    model.set_defaults(func=lambda args: _help(model))
    info = model_sub.add_parser("info", help="DOF, link length/radius, limits, tip at zero")
    info.add_argument("urdf", help="URDF file")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.set_defaults(func=_cmd_model_info)
    write = model_sub.add_parser("write", help="(re)write the shipped models (hrm16, hrm18)")
    write.add_argument("folder", help="target folder, e.g. models/urdf")
    write.set_defaults(func=_cmd_model_write)
    gen = model_sub.add_parser("generate", help="generate the URDF of a chain of universal joints")
    gen.add_argument("--name", default="hrm")
    gen.add_argument("--joints", type=int, default=8, help="number of universal joints")
    gen.add_argument("--link-length", type=float, default=0.1285, help="L_D [m]")
    gen.add_argument("--link-radius", type=float, default=0.05, help="d_w [m]")
    gen.add_argument("--joint-limit-deg", type=float, default=60.0, help="[deg]")
    gen.add_argument("--platform", action="store_true", help="add the 2-DOF mobile platform")
    gen.add_argument("-o", "--output", default="-", help="file, or - for stdout")
    gen.set_defaults(func=_cmd_model_generate)

    env = sub.add_parser("envelope", help="size of one corner's 3DSE and of the pipeline")
    env.add_argument(
        "--alpha-deg", type=_finite("--alpha-deg"), required=True, help="deflection angle [deg]"
    )
    env.add_argument(
        "--link-length", type=_finite("--link-length", positive=True), required=True, help="L_D [m]"
    )
    env.add_argument(
        "--link-radius", type=_finite("--link-radius", positive=True), required=True, help="d_w [m]"
    )
    env.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    env.add_argument("--plot", metavar="FILE.png", help="draw the corner")
    env.set_defaults(func=_cmd_envelope)

    probs = sub.add_parser("problems", help="list the shipped problems")
    probs.add_argument("--json", action="store_true", help="print JSON instead of text")
    probs.set_defaults(func=_cmd_problems)

    meth = sub.add_parser("methods", help="list the registered methods")
    meth.add_argument("--json", action="store_true", help="print JSON instead of text")
    meth.set_defaults(func=_cmd_methods)

    solve_p = sub.add_parser("solve", help="solve a problem with a method, certified")
    solve_p.add_argument("problem", help="problem file (TOML) or a shipped problem's name")
    solve_p.add_argument(
        "--method", required=True, help="planning method (`hrm-opt methods` lists them)"
    )
    solve_p.add_argument(
        "--seed", type=_seed, default=None, help=f"random seed, 0 .. {SEED_MAX} (2**32 - 1)"
    )
    solve_p.add_argument("--json", metavar="FILE", help="write the JSON result here")
    solve_p.add_argument(
        "--qp-solver",
        default=None,
        help="QP backend of the sqp method: auto (daqp, piqp for elastic QPs) or a qpsolvers name",
    )
    solve_p.add_argument(
        "--timing", action="store_true", help="time-parametrise the certified path (toppra)"
    )
    solve_p.add_argument("--rate", type=float, default=None, help="control rate [Hz], 100")
    solve_p.add_argument("--csv", metavar="FILE", help="write the timed trajectory as CSV")
    solve_p.add_argument("--npz", metavar="FILE", help="write the timed trajectory as NPZ")
    solve_p.set_defaults(func=_cmd_solve)

    view = sub.add_parser("view", help="show a problem and results in the browser (meshcat)")
    view.add_argument("problem", help="problem file (TOML) or a shipped problem's name")
    view.add_argument("--result", action="append", metavar="R.json", help="a JSON result")
    view.add_argument("--html", metavar="FILE", help="write a static HTML file instead")
    view.add_argument("--animate", action="store_true", help="animate the first success")
    view.add_argument("--3dse", dest="envelopes", metavar="METHODS",
                      help="draw the 3DSE of the sharpest corners of these methods' paths "
                      "(comma-separated; default: the first success)")  # fmt: skip
    view.add_argument("--no-wait", action="store_true", help=argparse.SUPPRESS)
    view.set_defaults(func=_cmd_view)

    cache = sub.add_parser("cache", help="the disk cache of built optimiser functions")
    cache_sub = cache.add_subparsers(dest="cache_command", parser_class=_Parser)
    cache.set_defaults(func=lambda args: _help(cache))
    cache_sub.add_parser("info", help="folder, entries and size").set_defaults(func=_cmd_cache)
    cache_sub.add_parser("clear", help="remove every entry").set_defaults(func=_cmd_cache)

    bench = sub.add_parser("bench", help="measure the speed targets (medians with spread)")
    bench.add_argument("--quick", action="store_true", help="3 repeats instead of 11")
    bench.add_argument("--only", default="", help="comma-separated sections")
    bench.add_argument("--json", metavar="FILE", help="write the measurements as JSON")
    bench.add_argument("--json-only", action="store_true", help="print nothing but errors")
    bench.add_argument(
        "--protocol",
        choices=("paper", "same-limit"),
        help="table_iii: how the targets are drawn (default both): one set from 60 deg "
        "configurations solved at every limit (paper), or per limit (same-limit)",
    )
    bench.add_argument(
        "--peer",
        action="append",
        default=[],
        choices=("drake", "pink"),
        help="also run a peer library in the reach section (repeatable; "
        "pip install 'hrm-opt[bench]')",
    )
    bench.set_defaults(func=_cmd_bench)

    for register in _REGISTRY:
        register(sub)
    return parser


#: Functions ``register(subparsers)`` adding further subcommands.
_REGISTRY: list[Callable] = [_batch.register]


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hrm-opt`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        func = getattr(args, "func", None)
        if func is None:
            parser.print_help(sys.stderr)
            return EXIT_BAD_INPUT
        return int(func(args))
    except _UsageError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except BadInputError as exc:
        print(f"hrm-opt: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("hrm-opt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
