# ruff: noqa: E501  (tables of problem-file snippets, one per line)
"""Scene events (``[[events]]``): parsing, the scene at a travel, certification by stretch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hrm_opt import load_problem, solve
from hrm_opt.certify.certifier import certify_trajectory, scene_after
from hrm_opt.exceptions import BadInputError

from ..conftest import ROOT

BASE = (ROOT / "problems" / "paper_cylinders.toml").read_text()


def _problem(tmp_path, events: str, task=None):
    text = BASE + "\n" + events
    if task is not None:
        text = text[: text.index("[task]")] + task + "\n" + events
    path = tmp_path / "ev.toml"
    path.write_text(text)
    return load_problem(path)


def test_events_apply_in_travel_order(tmp_path):
    p = _problem(
        tmp_path,
        """
[[events]]
at_travel = 0.6
action = "remove"
[events.obstacle]
name = "spare"

[[events]]
at_travel = 0.2
action = "add"
[events.obstacle]
name = "spare"
type = "sphere"
center = [1.2, 0.3, 0.0]
radius = 0.03

[[events]]
at_travel = 0.4
action = "move"
[events.obstacle]
name = "post_b0"
center = [1.74, 0.085, 0.0]
""",
    )
    assert [(e.at_travel, e.action, e.name) for e in p.events] == [
        (0.2, "add", "spare"), (0.4, "move", "post_b0"), (0.6, "remove", "spare")]  # fmt: skip
    names = lambda s: sorted(o.name for o in s.obstacles)  # noqa: E731
    assert "spare" not in names(p.scene_at(0.1)) and "spare" in names(p.scene_at(0.3))
    assert "spare" not in names(p.scene_at(0.7))
    moved = {o.name: o for o in p.scene_at(0.5).obstacles}["post_b0"]
    assert np.allclose(moved.position, [1.74, 0.085, 0.0]) and moved.radius == 0.04  # kept
    # the certifier's own reading of the same events
    assert sorted(o.name for o in scene_after(p, 0.3)) == names(p.scene_at(0.3))


@pytest.mark.parametrize(
    ("events", "field", "fragment"),
    [
        ('[[events]]\nat_travel = -0.1\naction = "remove"\n[events.obstacle]\nname = "post_a0"',
         "events[0].at_travel", "must not be negative"),
        ('[[events]]\nat_travel = 1.5\naction = "remove"\n[events.obstacle]\nname = "post_a0"',
         "events[0].at_travel", "past the goal"),
        ('[[events]]\nat_travel = 0.3\naction = "move"\n[events.obstacle]\nname = "post_x"',
         "events[0].obstacle.name", "no obstacle named 'post_x'"),
        ('[[events]]\nat_travel = 0.3\naction = "add"\n[events.obstacle]\nname = "post_a0"\n'
         'type = "sphere"\ncenter = [1, 0, 0]\nradius = 0.01', "events[0].obstacle.name", "exists"),
        ('[[events]]\nat_travel = 0.3\naction = "grow"\n[events.obstacle]\nname = "post_a0"',
         "events[0].action", "grow"),
        ('[[events]]\nat_travel = 0.3\naction = "move"\n[events.obstacle]\nname = "post_a0"\n'
         "radius = -1.0", "events[0].obstacle.radius", "positive"),
        ('[[events]]\nat_travel = 0.3\naction = "remove"\nwhen = 2\n[events.obstacle]\nname = "post_a0"',
         "events[0].when", "unknown field"),
    ],
)  # fmt: skip
def test_bad_events_name_the_file_and_field(tmp_path, events, field, fragment):
    with pytest.raises(BadInputError) as exc:
        _problem(tmp_path, events)
    assert exc.value.field == field and fragment in str(exc.value) and "ev.toml" in str(exc.value)


def test_a_motion_is_certified_against_the_scene_valid_then():
    """The nominal plan passes post_b0's true place only after it is revealed: against the
    true scene it collides; the same motion with the event after the goal does not (the
    stretch before an event is checked against the scene before it)."""
    p = load_problem("moved_post")
    nominal = load_problem("paper_cylinders")
    r = solve(nominal, "geometric")
    moved = certify_trajectory(p, r.d, r.q)
    assert not moved.passed and moved.clearance_obstacle == "post_b0"
    final = dataclasses.replace(p, scene=p.scene_at(np.inf), events=())
    alone = certify_trajectory(final, r.d, r.q)  # the whole motion against the true scene
    assert moved.min_clearance_m == pytest.approx(alone.min_clearance_m, abs=1e-9)
    late = dataclasses.replace(p, events=(dataclasses.replace(p.events[0], at_travel=r.d[-1] + 1),))
    assert certify_trajectory(late, r.d, r.q).min_clearance_m == pytest.approx(r.min_clearance_m)
    # the sample before the event is checked against the new scene too
    (e,) = p.events
    k = int(np.searchsorted(r.d, e.at_travel))
    assert r.d[k - 1] < e.at_travel <= r.d[k]


def test_events_need_a_traverse(tmp_path):
    text = (ROOT / "problems" / "reach_rows.toml").read_text()
    path = tmp_path / "r.toml"
    path.write_text(text.replace('file = "', 'file = "' + str(ROOT / "problems") + "/")
                    + '\n[[events]]\nat_travel = 0.1\naction = "remove"\n[events.obstacle]\nname = "x"\n')  # fmt: skip
    with pytest.raises(BadInputError, match="need a traverse task"):
        load_problem(path)


def test_the_summary_says_the_scene_changed(capsys):
    from hrm_opt.apps.cli import main

    assert main(["solve", "moved_post", "--method", "geometric"]) == 1  # a collision
    out = capsys.readouterr().out
    assert "scene events move post_b0 at d_B = 0.400 m" in out
    assert "clearance    -20.62 mm  (link_6_0 vs post_b0" in out
