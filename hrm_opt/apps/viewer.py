"""Browser views of problems and results with meshcat (live, or as one static HTML file).

:class:`SceneView` draws a problem — every obstacle (meshes included), the robot from its
URDF through Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer` (collision
geometry, in the arm colour :data:`ARM_COLOR`) — and adds results: the reference path,
each method's node polyline in its own colour under ``methods/<name>`` (the scene tree
in the browser is the legend), the 3DSE of selected corners and the virtual guiding
pipeline as translucent meshes, the certifier's closest point pair, a scan's camera
poses and axes, a reach task's targets (green: reached, red: missed) with an animation
that steps through the configuration of each target, and an animation of a timed
trajectory (meshcat's animation API; the platform moves with the arm).

``SceneView(...).save_html(path)`` writes a self-contained HTML file that needs no
server: geometry is sent once, the animation is sampled at ``fps`` frames per second
of motion time. ``hrm-opt view PROBLEM [--result R.json ...] [--html FILE]``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hrm_opt._files import atomic_write_text
from hrm_opt.apps.style import COLORS, hex_int, method_color, rgb

__all__ = ["SceneView", "ARM_COLOR", "view_results"]

#: colour of the arm's links, ``(r, g, b)`` in [0, 1] (the browser test looks for it)
ARM_COLOR = rgb(COLORS["arm"])
#: radius of the tube drawn along a method's node path [m]
PATH_TUBE = 0.01
#: reach targets: reached (certified), missed, no result
TARGET_REACHED, TARGET_MISSED, TARGET_PLAIN = (
    hex_int(COLORS[k]) for k in ("reached", "missed", "plain")
)
OBSTACLE_COLOR = hex_int(COLORS["obstacle"])
#: the failing corner and closest pair of a failed result, the 3DSE on request, the
#: marker on the reach target shown, the virtual guiding pipeline
FAILURE_COLOR, ENVELOPE_COLOR, HIGHLIGHT_COLOR, PIPELINE_COLOR = (
    hex_int(COLORS[k]) for k in ("failure", "envelope", "highlight", "pipeline")
)


def _color(method: str) -> int:
    """A method's registered display colour as ``0xRRGGBB``."""
    return hex_int(method_color(method))


class SceneView:
    """A meshcat scene of one problem.

    Parameters
    ----------
    problem : Problem
    vis : meshcat.Visualizer, optional
        An open visualizer (default: a new one, which starts meshcat's server on
        127.0.0.1).
    q : (nq,) array_like, optional
        Configuration the robot is shown in (default: the first of the first result
        added, else zero).
    """

    def __init__(self, problem, vis=None, q=None):
        import contextlib
        import io

        import meshcat

        self.problem = problem
        #: whether this view started the meshcat server (then :meth:`close` ends it)
        self.owns_server = vis is None
        if vis is None:
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL
                vis = meshcat.Visualizer()
        self.vis = vis
        #: one ``(method, colour, status, summary)`` row per result drawn
        self.legend: list[tuple[str, str, str, str]] = []
        #: start the animation when the page opens (static pages)
        self.autoplay = False
        #: an animation was set (the page then opens meshcat's controls, where it plays)
        self.has_animation = False
        self.vis.delete()
        self._robot_viz = None
        self._draw_obstacles()
        self._draw_robot(np.zeros(problem.robot.nq) if q is None else np.asarray(q, float))
        # a neutral background: meshcat's blue gradient swallows blue paths
        self.vis["/Background"].set_property("top_color", [0.97, 0.97, 0.97])
        self.vis["/Background"].set_property("bottom_color", [0.80, 0.82, 0.84])
        self.frame_scene()

    # ------------------------------------------------------------------ scene
    @property
    def url(self) -> str:
        return self.vis.url()

    def close(self) -> None:
        """End the meshcat server this view started (nothing for a given ``vis``); the
        view cannot draw afterwards."""
        proc = getattr(getattr(self.vis, "window", None), "server_proc", None)
        if not self.owns_server or proc is None or proc.poll() is not None:
            return
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except Exception:  # noqa: BLE001 - a server that ignores SIGTERM
            proc.kill()
            proc.wait(timeout=5)

    def __enter__(self) -> SceneView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _draw_obstacles(self) -> None:
        """Primitives for spheres, boxes and cylinders (a few bytes each), triangle
        meshes for capsules and meshes, points for point clouds; a problem's scene events
        drawn where they put an obstacle (translucent, in the failure colour), each with a
        row in the legend."""
        import meshcat.geometry as g

        mat = g.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=0.9, transparent=False)
        for o in self.problem.scene.obstacles:
            self._draw_obstacle(self.vis["obstacles"][o.name], o, mat)
        ghost = g.MeshLambertMaterial(color=FAILURE_COLOR, opacity=0.45, transparent=True)
        for k, e in enumerate(getattr(self.problem, "events", ())):
            where = f"at d_B = {1e3 * e.at_travel:.0f} mm"
            if e.obstacle is not None:
                self._draw_obstacle(self.vis["events"][f"{k}_{e.name}"], e.obstacle, ghost)
                where += " (translucent red: from then on)"
            self.legend.append((f"{e.action} {e.name}", COLORS["failure"], "scene event", where))

    @staticmethod
    def _draw_obstacle(node, o, mat) -> None:
        import meshcat.geometry as g

        T = np.eye(4)
        T[:3, :3], T[:3, 3] = np.asarray(o.rotation), np.asarray(o.position)
        if o.kind == "sphere":
            node.set_object(g.Sphere(o.radius), mat)
        elif o.kind == "box":
            node.set_object(g.Box([float(x) for x in o.size]), mat)
        elif o.kind == "cylinder":
            # meshcat's cylinder runs along its local y axis, ours along z
            node.set_object(g.Cylinder(o.length, o.radius), mat)
            T = T @ np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])
        elif o.kind == "points":  # a sensed cloud: its points, a voxel wide
            pts = np.asarray(o.points, dtype=np.float32).T
            colors = np.tile(np.asarray(rgb(COLORS["obstacle"]), np.float32)[:, None], pts.shape[1])
            node.set_object(
                g.PointsGeometry(pts, color=colors),  # meshcat colours points per vertex
                g.PointsMaterial(size=max(2.0 * float(o.resolution), 0.003), color=OBSTACLE_COLOR),
            )
        else:
            v, f = o.triangles(24)
            node.set_object(
                g.TriangularMeshGeometry(np.asarray(v, float), np.asarray(f, np.int32)), mat
            )
            return
        node.set_transform(T)

    def _draw_robot(self, q) -> None:
        from pinocchio.visualize import MeshcatVisualizer

        robot = self.problem.robot
        model = robot.model
        cm = robot.collision_model
        viz = MeshcatVisualizer(model, cm, cm)
        viz.initViewer(viewer=self.vis, loadModel=False)
        rgba = [*ARM_COLOR, 1.0]
        viz.loadViewerModel(rootNodeName="robot", collision_color=rgba, visual_color=rgba)
        viz.display(q)
        self._robot_viz = viz

    def set_camera(self, eye, target=(0.0, 0.0, 0.0)) -> None:
        """Put the camera at ``eye`` looking at ``target`` (world, z up) [m]. meshcat's
        camera always looks at (and orbits) the origin of its page, so the drawn scene
        (everything under ``/meshcat``) is shifted by ``-target`` to bring ``target``
        there."""
        eye, target = np.asarray(eye, float), np.asarray(target, float)
        self.vis.set_transform(_translation(-target))
        rel = eye - target
        # meshcat's camera frame is y-up: world (x, y, z) is (x, z, -y) there
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(rel[0]), float(rel[2]), float(-rel[1])]
        )
        self.vis["/Axes"].set_property("visible", False)  # they would mark the shifted origin

    def frame_scene(self) -> None:
        """A view from above at an angle that frames the obstacles (the robot's base
        when there are none): the camera behind the base's side of the scene, 50 deg
        above the horizon, far enough for the obstacles' box."""
        sc = self.problem.scene
        if len(sc):
            lo, hi = sc.aabb_lower.min(axis=0), sc.aabb_upper.max(axis=0)
        else:
            lo = hi = np.asarray(self.problem.base_position, float)
        centre = 0.5 * (lo + hi)
        size = max(float(np.linalg.norm(hi - lo)), 0.4)
        base = np.asarray(self.problem.base_position, float)
        back = centre[:2] - base[:2]  # looking from the base's side, slightly sideways
        back = back / np.linalg.norm(back) if np.linalg.norm(back) > 1e-9 else np.array([1.0, 0])
        side = np.array([-back[1], back[0]])
        horiz = -0.55 * back + 0.45 * side
        horiz /= np.linalg.norm(horiz)
        dist = 1.1 * size
        el = math.radians(50.0)
        eye = centre + dist * np.array([math.cos(el) * horiz[0], math.cos(el) * horiz[1],
                                        math.sin(el)])  # fmt: skip
        self.set_camera(eye, centre)

    def show(self, q) -> None:
        """Put the robot in configuration ``q``."""
        self._robot_viz.display(np.asarray(q, dtype=float))

    # ------------------------------------------------------------------ results
    def add_polyline(self, name: str, points, color: int, linewidth: float = 3.0,
                     tube: float = 0.0) -> None:  # fmt: skip
        """A polyline under ``name`` (e.g. ``"methods/nlp"``) [m]; with ``tube`` [m] a tube
        of that radius (one cylinder per segment: WebGL draws every line 1 pixel wide,
        whatever ``linewidth`` says) with a ball at each node."""
        import meshcat.geometry as g

        pts = np.asarray(points, dtype=float)
        if len(pts) < 2:
            return
        node = self.vis
        for part in name.split("/"):
            node = node[part]
        node["line"].set_object(
            g.Line(
                g.PointsGeometry(pts.T.copy()),
                g.LineBasicMaterial(color=color, linewidth=linewidth),
            )
        )
        node["nodes"].set_object(
            g.Points(g.PointsGeometry(pts.T.copy()), g.PointsMaterial(size=0.012, color=color))
        )
        if tube > 0:
            mat = g.MeshLambertMaterial(color=color)
            for k in range(len(pts) - 1):
                a, b = pts[k], pts[k + 1]
                length = float(np.linalg.norm(b - a))
                if length < 1e-9:
                    continue
                seg = node["tube"][f"s{k}"]
                seg.set_object(g.Cylinder(length, tube), mat)
                seg.set_transform(_segment_transform(a, b))
            for k, p in enumerate(pts):
                ball = node["tube"][f"n{k}"]
                ball.set_object(g.Sphere(1.6 * tube), mat)
                ball.set_transform(_translation(p))

    def add_result(self, result, corners=()) -> None:
        """Draw a :class:`~hrm_opt.result.Result`: nodes (or scan poses), closest pair,
        the 3DSE of ``corners`` (node indices), and show its first configuration; the
        result gets a row in the page's legend (:meth:`html`)."""
        import meshcat.geometry as g

        self.legend.append(_legend_row(result))

        color = _color(result.method)
        base = f"methods/{result.method}"
        kind = getattr(self.problem.task, "kind", "")
        if kind == "scan":
            path = self.problem.task.path
            self.add_polyline(f"{base}/scan_path", path.positions, color)
            axes = np.asarray(path.axes)
            seg = np.empty((3, 2 * len(axes)))
            seg[:, 0::2] = np.asarray(path.positions).T
            seg[:, 1::2] = (np.asarray(path.positions) + 0.04 * axes).T
            self.vis[base]["camera_axes"].set_object(
                g.LineSegments(g.PointsGeometry(seg), g.LineBasicMaterial(color=0x000000))
            )
        elif kind == "reach":
            self.add_targets(result, name=f"{base}/targets")
        elif result.nodes is not None:
            self.add_polyline(base, result.nodes, color, tube=PATH_TUBE)
        elif (result.stats or {}).get("failed_nodes"):
            # a failed plan: the nodes as far as it got, and the corner that stopped it
            stopped = np.asarray(result.stats["failed_nodes"], dtype=float)
            self.add_polyline(f"{base}/stopped", stopped, color, tube=0.5 * PATH_TUBE)
            c = result.stats.get("failed_corner")
            if c is not None and 0 <= int(c) < len(stopped):
                mark = self.vis[base]["failing_corner"]
                mark.set_object(
                    g.Sphere(0.03),
                    g.MeshLambertMaterial(color=FAILURE_COLOR, opacity=0.6, transparent=True),
                )
                mark.set_transform(_translation(stopped[int(c)]))
        if result.reference is not None and len(result.reference) > 1:
            self.add_polyline("reference", result.reference, _color("reference"), 1.5)
        cert = result.certificate or {}
        pair = cert.get("clearance_points") or []
        if len(pair) == 2 and all(p is not None for p in pair):
            pts = np.asarray(pair, dtype=float).T.copy()
            self.vis[base]["closest_pair"].set_object(
                g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=FAILURE_COLOR, linewidth=4))
            )
            for k, p in enumerate(pair):
                ball = self.vis[base]["closest_pair"][f"p{k}"]
                ball.set_object(g.Sphere(0.006), g.MeshLambertMaterial(color=FAILURE_COLOR))
                ball.set_transform(_translation(p))
        if corners and result.nodes is not None:
            self.add_envelopes(result.nodes, corners, name=f"{base}/3dse")
        if result.q is not None and len(result.q):
            first = np.asarray(result.q[0], dtype=float)
            if np.all(np.isfinite(first)):
                self.show(first)

    def add_targets(self, result=None, name: str = "targets") -> None:
        """A reach task's targets as small spheres under ``name``/``t<k>`` (one node per
        target, so the scene tree lists them): green where ``result`` reached the target
        (certified), red where not, grey without a result; with axes, a short line along
        each target's axis."""
        import meshcat.geometry as g

        task = self.problem.task
        targets = np.asarray(task.targets, dtype=float)
        points = list(result.points) if result is not None and result.points else []
        for k, t in enumerate(targets):
            if k < len(points):
                c = TARGET_REACHED if points[k].success else TARGET_MISSED
            else:
                c = TARGET_PLAIN
            node = self.vis[name][f"t{k}"]
            node.set_object(g.Sphere(0.008), g.MeshLambertMaterial(color=c))
            node.set_transform(_translation(t))
        if task.axes is not None:
            axes = np.asarray(task.axes, dtype=float)
            seg = np.empty((3, 2 * len(axes)))
            seg[:, 0::2] = targets.T
            seg[:, 1::2] = (targets - 0.04 * axes).T  # the tool arrives along its axis
            self.vis[name]["axes"].set_object(
                g.LineSegments(g.PointsGeometry(seg), g.LineBasicMaterial(color=0x000000))
            )

    def step_through(self, qs, seconds: float = 1.0, fps: float = 10.0) -> int:
        """An animation that shows the configurations ``qs`` one after another, each held
        ``seconds`` [s] (a reach result: one per target; NaN rows, the targets not
        solved, are skipped), so the animation's time slider steps through them; a
        marker ring (``"current_target"``) moves to the target shown. Returns the
        number of configurations shown."""
        qs = np.asarray(qs, dtype=float)
        shown = [k for k in range(len(qs)) if np.all(np.isfinite(qs[k]))]
        if not shown:
            return 0
        t = np.repeat(np.arange(len(shown), dtype=float) * seconds, 2)
        t[1::2] += seconds - 1.0 / fps
        q = np.repeat(qs[shown], 2, axis=0)
        marks = None
        if getattr(self.problem.task, "kind", "") == "reach":
            import meshcat.geometry as g

            targets = np.asarray(self.problem.task.targets, dtype=float)
            ring = self.vis["current_target"]
            ring.set_object(
                g.Sphere(0.016),
                g.MeshLambertMaterial(color=HIGHLIGHT_COLOR, opacity=0.45, transparent=True),
            )
            marks = ("current_target", np.repeat(targets[shown], 2, axis=0))
        self.animate(t, q, fps=fps, follow=marks)
        return len(shown)

    def add_envelopes(self, nodes, corners, name: str = "3dse", opacity: float = 0.35) -> None:
        """Translucent 3DSE meshes of the given corners ``T_i`` of a node path."""
        import meshcat.geometry as g

        from hrm_opt.geometry.envelope import SafetyEnvelope

        robot = self.problem.robot
        P = np.asarray(nodes, dtype=float)
        for i in corners:
            if not 0 < i < len(P) - 1:
                continue
            env = SafetyEnvelope.from_nodes(
                P[i - 1], P[i], P[i + 1], robot.link_length, robot.link_radius, length_rtol=1e-3
            )
            v, f = env.mesh(120)
            self.vis[name][f"T{i}"].set_object(
                g.TriangularMeshGeometry(np.asarray(v, float), np.asarray(f, np.int32)),
                g.MeshLambertMaterial(color=ENVELOPE_COLOR, opacity=opacity, transparent=True),
            )

    def add_pipeline(self, polyline, radius: float, opacity: float = 0.2) -> None:
        """The virtual guiding pipeline: a translucent tube of ``radius`` [m] around a
        polyline (one cylinder per segment, spheres at the joints)."""
        import meshcat.geometry as g

        mat = g.MeshLambertMaterial(color=PIPELINE_COLOR, opacity=opacity, transparent=True)
        P = np.asarray(polyline, dtype=float)
        step = max(1, len(P) // 60)
        P = P[::step] if len(P) > 2 else P
        for k in range(len(P) - 1):
            a, b = P[k], P[k + 1]
            length = float(np.linalg.norm(b - a))
            if length < 1e-9:
                continue
            node = self.vis["pipeline"][f"s{k}"]
            node.set_object(g.Cylinder(length, radius), mat)
            node.set_transform(_segment_transform(a, b))

    def animate(self, t, q, fps: float = 10.0, follow=None) -> int:
        """Animate the robot along a timed trajectory ``(t [s], q)``; returns the frames.
        ``follow = (node name, (len(t), 3) positions [m])`` moves that scene node along
        (piecewise constant between the samples)."""
        import meshcat.animation as ma
        import pinocchio as pin

        viz = self._robot_viz
        t = np.asarray(t, dtype=float)
        q = np.asarray(q, dtype=float)
        frames = np.arange(0.0, t[-1] + 1e-9, 1.0 / fps)
        anim = ma.Animation(default_framerate=fps)
        gm, gd = viz.visual_model, viz.visual_data
        for k, tk in enumerate(frames):
            qk = np.array([np.interp(tk, t, q[:, j]) for j in range(q.shape[1])])
            pin.forwardKinematics(viz.model, viz.data, qk)
            pin.updateGeometryPlacements(viz.model, viz.data, gm, gd)
            with anim.at_frame(self.vis, k) as frame:
                for gi, go in enumerate(gm.geometryObjects):
                    path = viz.getViewerNodeName(go, pin.GeometryType.VISUAL)
                    M = gd.oMg[gi].homogeneous
                    frame[path].set_transform(M)
                if follow is not None:
                    i = int(np.searchsorted(t, tk, side="right")) - 1
                    frame[follow[0]].set_transform(_translation(follow[1][max(i, 0)]))
        self.vis.set_animation(anim, play=self.autoplay)
        self.has_animation = True
        return len(frames)

    # ------------------------------------------------------------------ output
    def html(self) -> str:
        """The scene as a self-contained HTML page (no server needed to open it), titled
        with the problem's name, with a legend in its top-left corner: per result the
        method in its colour, its status and what it achieved (length, clearance)."""
        import html as html_lib

        page = self.vis.static_html()
        title = f"hrm_opt: {self.problem.name}"
        page = page.replace("<title>MeshCat</title>", f"<title>{html_lib.escape(title)}</title>", 1)
        rows = "".join(
            f'<div><span style="display:inline-block;width:14px;height:14px;'
            f'background:{color};margin-right:6px;vertical-align:middle"></span>'
            f"<b>{html_lib.escape(method)}</b> {html_lib.escape(status)}"
            f"{' &middot; ' + html_lib.escape(summary) if summary else ''}</div>"
            for method, color, status, summary in self.legend
        )
        box = (
            '<div id="hrm-opt-legend" style="position:absolute;top:8px;left:8px;z-index:10;'
            "background:rgba(255,255,255,0.88);padding:6px 10px;border-radius:4px;"
            'font:13px sans-serif;color:#111">'
            f"<div><b>{html_lib.escape(self.problem.name)}</b></div>{rows}</div>"
        )
        page = page.replace('<div id="meshcat-pane">', box + '<div id="meshcat-pane">', 1)
        if self.has_animation:  # its play button and time slider, without opening menus
            page = page.replace("</body>", "<script>viewer.gui.open();</script></body>", 1)
        return page

    def save_html(self, path) -> int:
        """Write :meth:`html` to ``path``; returns its size in bytes."""
        text = self.html()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
        return path.stat().st_size


def _legend_row(result) -> tuple[str, str, str, str]:
    """``(method, "#rrggbb", status, summary with units)`` of a result for the legend."""
    parts = []
    points = list(getattr(result, "points", None) or [])
    if points:
        parts.append(f"{sum(p.success for p in points)} / {len(points)} points")
    elif result.path_length_m is not None and math.isfinite(result.path_length_m):
        parts.append(f"length {result.path_length_m * 1e3:.0f} mm")
    c = result.min_clearance_m
    if c is not None and math.isfinite(c):
        parts.append(f"clearance {c * 1e3:.1f} mm")
    stats = result.stats or {}
    if stats.get("failed_corner") is not None:
        who = stats.get("failed_obstacle") or "an obstacle"
        parts.append(f"stopped at T_{stats['failed_corner']} (3DSE vs {who}, red ball)")
    return result.method, method_color(result.method), result.status.value, ", ".join(parts)


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.asarray(p, dtype=float)
    return T


def _segment_transform(a, b) -> np.ndarray:
    """Transform putting meshcat's cylinder (axis ``y``, centred) on the segment ``a b``."""
    d = (b - a) / np.linalg.norm(b - a)
    y = np.array([0.0, 1.0, 0.0])
    v = np.cross(y, d)
    s, c = np.linalg.norm(v), float(y @ d)
    if s < 1e-12:
        R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = v / s
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        ang = math.atan2(s, c)
        R = np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * K @ K
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = 0.5 * (a + b)
    return T


def view_results(problem, results=(), timed=None, corners=None, pipeline_radius=None, vis=None,
                 envelopes=None):  # fmt: skip
    """A :class:`SceneView` with results drawn, the 3DSE of ``corners`` (default: the
    three sharpest corners of each path) of the results whose method is in
    ``envelopes`` (default: the first successful result with nodes), the pipeline (if
    ``pipeline_radius`` [m] is given, around the first result's reference) and the
    animation of ``timed`` (a :class:`~hrm_opt.timing.parametrize.TimedTrajectory`)."""
    view = SceneView(problem, vis=vis)
    view.autoplay = timed is not None  # asked for an animation: it plays on opening
    first_nodes = next((r for r in results if r.nodes is not None and r.success), None)
    for r in results:
        chosen = ()
        wanted = r is first_nodes if envelopes is None else r.method in envelopes
        if wanted and r.nodes is not None and problem.task.kind == "traverse":
            if corners is None:
                from hrm_opt.geometry.tracking import deflection_angles

                bends = deflection_angles(np.asarray(r.nodes))
                # bends[j] is the deflection at node T_{j+1}
                chosen = tuple(int(j) + 1 for j in np.argsort(bends)[::-1][:3])
            else:
                chosen = tuple(corners)
        view.add_result(r, corners=chosen)
    if pipeline_radius is not None and first_nodes is not None:
        ref = first_nodes.reference if first_nodes.reference is not None else first_nodes.nodes
        view.add_pipeline(ref, pipeline_radius)
    if timed is not None and timed.success:
        view.animate(timed.t, timed.q)
    elif problem.task.kind == "reach":
        shown = next((r for r in results if r.q is not None and len(r.q)), None)
        if shown is None:
            view.add_targets()
        else:  # one configuration per target, a second each, on the time slider
            view.step_through(shown.q)
    return view
