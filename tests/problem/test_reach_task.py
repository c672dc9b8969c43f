"""Reach problems (``kind = "reach"``): parsing, targets files, validation in one line
naming file and field, and the targets ruled out before any solve."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.problem.problem import ReachTask, load_problem, parse_problem

REACH = """
name = "r"
[robot]
urdf = "models/urdf/hrm16.urdf"
[[obstacles]]
type = "cylinder"
name = "post"
center = [0.5, 0.3, 0.0]
axis = [0, 0, 1]
radius = 0.03
length = 0.6
[task]
kind = "reach"
"""


def _parse(task: str, tmp_path=None):
    text = REACH + task
    if tmp_path is None:
        return parse_problem(text, source="r.toml")
    path = tmp_path / "r.toml"
    path.write_text(text)
    return load_problem(path)


def test_reach_rows_loads():
    p = load_problem("reach_rows")
    task = p.task
    assert isinstance(task, ReachTask) and task.kind == "reach"
    assert task.targets.shape == (50, 3) and task.axes is None and not task.orientation
    assert task.margin == 0.005 and task.tolerance == 0.001 and not task.sequence
    assert np.array_equal(task.start, p.robot.neutral())
    assert task.infeasible == ("",) * 50
    assert not p.robot.has_platform


def test_defaults_and_axes_are_normalised():
    p = _parse("targets = [[0.8, 0.0, 0.1], [0.7, 0.2, 0.0]]\naxes = [[2, 0, 0], [0, 0, -3]]\n")
    t = p.task
    assert t.tolerance == 1e-3 and t.margin == 5e-3 and t.axis_tolerance_deg == 5.0
    assert t.orientation and np.allclose(t.axes, [[1, 0, 0], [0, 0, -1]])
    assert t.sequence is False and len(t) == 2


def test_start_list_and_sequence():
    q = [0.1, 0.0] + [0.0] * 14
    p = _parse(f"targets = [[0.8, 0.0, 0.1]]\nstart = {q}\nsequence = true\n")
    assert np.allclose(p.task.start, q) and p.task.sequence


@pytest.mark.parametrize("header", ["", "x, y, z, ax, ay, az\n"])
def test_targets_file_relative_to_the_problem(tmp_path, header):
    (tmp_path / "pts").mkdir()
    (tmp_path / "pts" / "t.csv").write_text(
        f"# targets\n{header}0.8, 0.0, 0.1, 0, 0, 2\n\n0.7, 0.1, 0.0, 1, 0, 0  # second\n"
    )
    p = _parse('targets_file = "pts/t.csv"\n', tmp_path)
    assert np.allclose(p.task.targets, [[0.8, 0.0, 0.1], [0.7, 0.1, 0.0]])
    assert np.allclose(p.task.axes, [[0, 0, 1], [1, 0, 0]])


def test_targets_file_of_three_columns(tmp_path):
    (tmp_path / "t.csv").write_text("0.8,0,0.1\n0.7,0.1,0\n")
    p = _parse('targets_file = "t.csv"\n', tmp_path)
    assert p.task.targets.shape == (2, 3) and p.task.axes is None


BAD = [
    ("targets = []\n", "task.targets", "at least 1"),
    ("targets = [[0.8, nan, 0.1]]\n", "task.targets[0]", "finite"),
    ('targets = [[0.8, "a", 0.1]]\n', "task.targets[0]", "[x, y, z]"),
    ("targets = [[0.8, 0.1]]\n", "task.targets[0]", "[x, y, z]"),
    ("", "task.targets", "exactly one of"),
    ('targets = [[0.8, 0, 0]]\ntargets_file = "t.csv"\n', "task.targets", "exactly one of"),
    ("targets = [[0.8, 0, 0]]\nstart = [0.0, 0.0]\n", "task.start", "list of 16"),
    (
        "targets = [[0.8, 0, 0]]\nstart = [" + ", ".join(["1.2"] + ["0"] * 15) + "]\n",
        "task.start",
        "outside the joint limits",
    ),  # fmt: skip
    ('targets = [[0.8, 0, 0]]\nstart = "curled"\n', "task.start", '"zero"'),
    (
        "targets = [[0.8, 0, 0], [0.7, 0, 0]]\naxes = [[1, 0, 0], [0, 0, 0]]\n",
        "task.axes[1]",
        "zero length",
    ),  # fmt: skip
    ("targets = [[0.8, 0, 0], [0.7, 0, 0]]\naxes = [[1, 0, 0]]\n", "task.axes", "one axis"),
    ("targets = [[0.8, 0, 0]]\nmargin = -0.001\n", "task.margin", "negative"),
    ("targets = [[0.8, 0, 0]]\ntolerance = 0\n", "task.tolerance", "positive"),
    ("targets = [[0.8, 0, 0]]\nsequence = 1\n", "task.sequence", "true or false"),
    ("targets = [[0.8, 0, 0]]\ngoal = [1, 0, 0]\n", "task.goal", "unknown field"),
]


@pytest.mark.parametrize(("task", "field", "needle"), BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_reach_tasks_are_one_line_naming_file_and_field(task, field, needle):
    with pytest.raises(BadInputError) as info:
        _parse(task)
    exc = info.value
    assert exc.source == "r.toml" and exc.field == field, str(exc)
    assert needle in str(exc) and "\n" not in str(exc)


@pytest.mark.parametrize(
    ("csv", "needle"),
    [
        ("", "no targets"),
        ("0.8, 0, 0.1\n0.7, zero, 0\n", "line 2: not numbers"),
        ("0.8, 0, 0.1, 1\n", "3 or 6 columns"),
        ("0.8, 0, 0.1\n0.7, 0, 0, 1, 0, 0\n", "line 2: 6 columns"),
        ("0.8, nan, 0.1\n", "finite"),
        ("0.8, 0, 0.1, 0, 0, 0\n", "zero length"),
    ],
)
def test_bad_targets_files(tmp_path, csv, needle):
    (tmp_path / "t.csv").write_text(csv)
    with pytest.raises(BadInputError) as info:
        _parse('targets_file = "t.csv"\n', tmp_path)
    assert info.value.source == str(tmp_path / "r.toml")
    assert info.value.field.startswith("task.targets_file") and needle in str(info.value)


def test_missing_targets_file(tmp_path):
    with pytest.raises(BadInputError, match="file not found") as info:
        _parse('targets_file = "nothere.csv"\n', tmp_path)
    assert info.value.field == "task.targets_file"


def test_targets_no_method_can_reach_are_screened_not_refused():
    """Inside an obstacle, closer to one than the margin, beyond the arm: reasons per
    target on loading (the file itself is fine)."""
    p = _parse("targets = [[0.5, 0.3, 0.0], [0.5, 0.332, 0.0], [0.8, 0.0, 0.1], [1.2, 0, 0]]\n")
    why = p.task.infeasible
    assert why[0].startswith("inside obstacle 'post'")
    assert "closer than the margin" in why[1] and "'post'" in why[1]
    assert why[2] == ""
    assert why[3].startswith("out of reach: 1.200 m") and "1.028 m long" in why[3]


def test_a_platform_robot_is_accepted_with_its_start():
    text = REACH.replace("hrm16", "hrm18") + "targets = [[0.8, 0.0, 0.1]]\n"
    p = parse_problem(text, source="r.toml")
    assert p.robot.has_platform and len(p.task.start) == p.robot.nq
