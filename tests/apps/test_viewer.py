"""The meshcat scene as a static HTML file, rendered by a real (headless) Chromium."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from hrm_opt.apps.viewer import ARM_COLOR, view_results
from hrm_opt.methods import solve
from hrm_opt.problem.problem import load_problem
from hrm_opt.timing.parametrize import time_parametrize

from ..conftest import ROOT


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def html(tmp_path_factory):
    p = load_problem(ROOT / "problems" / "paper_cylinders.toml")
    results = [solve(p, m) for m in ("inflation", "geometric")]
    timed = time_parametrize(p, results[1])
    view = view_results(p, results, timed=timed, pipeline_radius=0.073)
    f = tmp_path_factory.mktemp("view") / "paper_cylinders.html"
    size = view.save_html(f)
    print(f"\nstatic HTML of paper_cylinders: {size / 1024:.0f} KiB")
    return f, size


def test_static_html_is_self_contained(html):
    f, size = html
    text = f.read_text()
    assert "<html" in text.lower() and "meshcat" in text.lower()
    assert "127.0.0.1" not in text.split("<script")[0]  # no server needed to open it
    assert size < 3_000_000


def _orange_pixels(png) -> int:
    import matplotlib.image as mpimg
    from matplotlib.colors import rgb_to_hsv

    img = mpimg.imread(png)[..., :3]
    hsv = rgb_to_hsv(img)
    target = rgb_to_hsv(np.array([[ARM_COLOR]]))[0, 0, 0]
    hue = np.abs(hsv[..., 0] - target)
    return int(np.sum((hue < 0.04) & (hsv[..., 1] > 0.6) & (hsv[..., 2] > 0.35)))


def _chromium_cmd(tmp_path, name: str, *args: str) -> list[str]:
    """Headless Chromium (software WebGL) with its own profile, then ``args``; skips the
    test without Chromium."""
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium found (.ci/run installs Debian's chromium with apt-get)")
    return [
        exe, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--disable-background-networking", "--disable-quic",
        "--no-first-run", "--disable-component-update", "--disable-sync",
        f"--user-data-dir={tmp_path / ('profile_' + name)}", *args,
    ]  # fmt: skip


def _screenshot(html_file, tmp_path, name: str, size: str = "1000,700"):
    """A Chromium screenshot of a static page (5 s of virtual time to render)."""
    png = tmp_path / f"{name}.png"
    cmd = _chromium_cmd(tmp_path, name, f"--window-size={size}", "--virtual-time-budget=5000",
                        f"--screenshot={png}", html_file.as_uri())  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert png.exists(), proc.stderr[-2000:]
    return png


@pytest.mark.slow  # 6-7 s: the full suite runs it (make test-fast: the legend test)
def test_scene_renders_in_chromium(html, tmp_path):
    f, _ = html
    png = _screenshot(f, tmp_path, "shot", size="800,600")
    n = _orange_pixels(png)
    print(f"\narm-coloured pixels in the 800x600 screenshot: {n}")
    assert n > 2000, "the arm is not visible: the scene did not render"


def _green_pixels(png) -> int:
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.sum((g > 0.45) & (g > r + 0.2) & (g > b + 0.2)))


def _commands(html: str) -> list[dict]:
    """The meshcat commands a static page replays (base64 msgpack blobs)."""
    import base64
    import re

    import umsgpack

    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_a_reach_result_shows_its_targets_and_steps_through_them(tmp_path):
    """Every target is a node of the scene (reached green, the unreachable one red) and
    the animation holds one configuration per reached target, with the marker on its
    target; rendered by Chromium, the targets show."""
    from hrm_opt.apps.viewer import TARGET_MISSED, TARGET_REACHED

    from ..methods.test_reach import TARGETS, _problem

    p = _problem(TARGETS.replace("[0.9, 0.05, -0.15]", "[3.0, 0.0, 0.0]"))  # the last: too far
    r = solve(p, "qp")
    assert [pt.success for pt in r.points] == [True, True, False]
    view = view_results(p, [r])
    cmds = _commands(view.html())
    colors = {
        c["path"].rsplit("/", 1)[-1]: c["object"]["materials"][0]["color"]
        for c in cmds
        if c["type"] == "set_object" and "/targets/" in c["path"]
    }
    assert colors == {"t0": TARGET_REACHED, "t1": TARGET_REACHED, "t2": TARGET_MISSED}
    anim = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anim) == 1
    clips = {a["path"]: a["clip"] for a in anim[0]["animations"]}
    marker = next(v for k, v in clips.items() if k.endswith("current_target"))
    track = next(t for t in marker["tracks"] if t["name"] == ".position")
    seen = {tuple(np.round(k["value"], 6)) for k in track["keys"]}
    assert seen == {tuple(np.round(t, 6)) for t in p.task.targets[:2]}
    f = tmp_path / "reach.html"
    view_results(p, [r]).save_html(f)
    png = _screenshot(f, tmp_path, "reach", size="800,600")
    assert _orange_pixels(png) > 2000, "the arm is not visible"
    assert _green_pixels(png) > 20, "the reached targets are not visible"


@pytest.mark.slow  # 4-8 s: the full suite runs it, make test-fast does not
def test_the_page_has_the_problem_as_title_a_legend_and_plays_its_animation(html, tmp_path):
    """The title names the problem; the legend, rendered by Chromium (its DOM after the
    scripts ran), names each method with its status and figures in mm; the animation
    asked for starts when the page opens."""
    f, _ = html
    text = f.read_text()
    assert "<title>hrm_opt: paper_cylinders</title>" in text
    anim = [c for c in _commands(text) if c["type"] == "set_animation"]
    assert len(anim) == 1 and anim[0]["options"]["play"] is True
    assert "<script>viewer.gui.open();</script>" in text  # play control and time slider shown
    cmd = _chromium_cmd(tmp_path, "dom", "--virtual-time-budget=1000", "--dump-dom", f.as_uri())
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    import re

    legend = re.search(r'<div id="hrm-opt-legend".*?</div></div>', dom, re.S)
    assert legend, dom[:2000]
    words = re.sub(r"<[^>]+>", " ", legend.group(0))
    assert "geometric" in words and "success" in words and "inflation" in words
    assert "collision" in words and " mm" in words


def _pixels_near(png, hex_color: str, tol: float = 0.03, skip_top: int = 90) -> int:
    """Pixels of a colour's hue (within ``tol`` of the hue circle; saturated and not dark:
    the shading of lit surfaces changes brightness, not hue), below the legend's rows."""
    import matplotlib.image as mpimg
    from matplotlib.colors import rgb_to_hsv

    hsv = rgb_to_hsv(mpimg.imread(png)[skip_top:, :, :3])
    c = np.array([int(hex_color[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    h = rgb_to_hsv(c[None, None])[0, 0, 0]
    d = np.abs(hsv[..., 0] - h)
    d = np.minimum(d, 1.0 - d)
    return int(np.sum((d < tol) & (hsv[..., 1] > 0.5) & (hsv[..., 2] > 0.3)))


@pytest.mark.slow  # 3-4 s: the full suite runs it
def test_each_method_path_shows_in_its_colour(tmp_path):
    """The default camera frames the posts; each method's node path is a tube in the
    registry's colour, visible beside the legend's swatch."""
    from hrm_opt.methods.registry import method_color

    p = load_problem(ROOT / "problems" / "paper_cylinders.toml")
    results = [solve(p, m) for m in ("geometric", "inflation")]
    f = tmp_path / "pc.html"
    view_results(p, results).save_html(f)
    png = _screenshot(f, tmp_path, "pc")
    for m in ("geometric", "inflation"):
        n = _pixels_near(png, method_color(m))
        assert n > 300, (m, n)


@pytest.mark.slow  # 3-4 s: the full suite runs it
def test_a_failed_result_shows_where_it_stopped(tmp_path):
    """s_slot with geometric fails at corner T_2 against wall_a_ym: the legend says so and
    a red ball marks the corner in the rendered scene."""
    p = load_problem(ROOT / "problems" / "s_slot.toml")
    r = solve(p, "geometric")
    assert not r.success and r.stats["failed_corner"] == 2
    assert r.stats["failed_obstacle"] == "wall_a_ym" and len(r.stats["failed_nodes"]) > 3
    view = view_results(p, [r])
    assert "stopped at T_2 (3DSE vs wall_a_ym" in view.legend[0][3]
    f = tmp_path / "ss.html"
    view.save_html(f)
    assert _pixels_near(_screenshot(f, tmp_path, "ss"), "#ff0000") > 100


def test_the_3dse_is_drawn_for_the_methods_asked():
    """By default the first success gets its corners' 3DSE; ``envelopes`` names methods
    (a failed path too), each getting its own under ``methods/<name>/3dse``."""
    p = load_problem(ROOT / "problems" / "paper_cylinders.toml")
    results = [solve(p, m) for m in ("geometric", "inflation")]

    def drawn(view):
        paths = {c["path"] for c in _commands(view.html()) if c["type"] == "set_object"}
        return {m for m in ("geometric", "inflation") if any(f"/{m}/3dse/" in x for x in paths)}

    assert drawn(view_results(p, results)) == {"geometric"}
    assert drawn(view_results(p, results, envelopes=["inflation"])) == {"inflation"}
    both = view_results(p, results, envelopes=["inflation", "geometric"])
    assert drawn(both) == {"geometric", "inflation"}


def test_a_point_cloud_is_drawn_as_its_points_in_the_obstacle_colour():
    from hrm_opt.apps.viewer import OBSTACLE_COLOR

    p = load_problem("paper_cylinders_scan")
    cmds = _commands(view_results(p).html())
    (cloud,) = [c for c in cmds if c.get("path", "").endswith("obstacles/posts_scan")
                and c["type"] == "set_object"]  # fmt: skip
    obj = cloud["object"]
    assert obj["materials"][0]["type"] == "PointsMaterial"
    geom = obj["geometries"][0]["data"]["attributes"]
    assert len(geom["position"]["array"].data) == 4 * 3 * 13843  # every point, float32
    first = np.frombuffer(geom["color"]["array"].data, np.float32)[:3]
    assert np.allclose(first, [(OBSTACLE_COLOR >> s & 0xFF) / 255 for s in (16, 8, 0)], atol=1e-6)


def test_a_scene_event_is_drawn_where_it_puts_the_obstacle_and_named_in_the_legend():
    from hrm_opt.apps.viewer import FAILURE_COLOR

    p = load_problem("moved_post")
    view = view_results(p)
    page = view.html()
    assert "<b>move post_b0</b> scene event &middot; at d_B = 400 mm" in page
    (ghost,) = [c for c in _commands(page) if c.get("path", "").endswith("events/0_post_b0")
                and c["type"] == "set_object"]  # fmt: skip
    material = ghost["object"]["materials"][0]
    assert material["color"] == FAILURE_COLOR and material["opacity"] == pytest.approx(0.45)
    (moved,) = [c for c in _commands(page) if c.get("path", "").endswith("events/0_post_b0")
                and c["type"] == "set_transform"]  # fmt: skip
    assert np.allclose(
        np.asarray(moved["matrix"]).reshape(4, 4, order="F")[:3, 3], [1.74, 0.085, 0]
    )
