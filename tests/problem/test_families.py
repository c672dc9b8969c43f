"""Generated families: specs checked (size, seeds, gaps) before any member is generated."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.problem.families import MAX_FAMILY_SIZE, FamilySpec, family_problems, parse_family
from hrm_opt.ranges import SEED_MAX


@pytest.mark.parametrize(
    ("spec", "field", "needle"),
    [
        ("family:cylinders?n=999999999999", "n", f"must be in 1 .. {MAX_FAMILY_SIZE} problems"),
        ("family:cylinders?n=0", "n", "must be in 1 .."),
        ("family:cylinders?n=1&seed=-5", "seed", "got -5"),
        (f"family:cylinders?n=1&seed={SEED_MAX + 1}", "seed", f"must be in 0 .. {SEED_MAX}"),
        (f"family:cylinders?n=2&seed={SEED_MAX}", "seed", f"must be in 0 .. {SEED_MAX - 1}"),
        ("family:cylinders?n=abc", "n", "must be an integer"),
        ("family:cylinders?n=1e3", "n", "must be an integer"),
        ("family:cylinders?gap=nan", "gap", "0 < low <= high <= 5"),
        ("family:cylinders?gap=2..1", "gap", "0 < low <= high"),
        ("family:cylinders?gap=1e300", "gap", "0 < low <= high <= 5"),
        ("family:cylinders?size=3", "size", "unknown key"),
        ("family:cylinders?n", "family", "malformed query"),
        ("family:cones?n=3", "family", "unknown family 'cones'"),
    ],
)
def test_bad_specs_are_refused_at_once(spec, field, needle):
    t0 = time.perf_counter()
    with pytest.raises(BadInputError) as exc:
        parse_family(spec)
    assert time.perf_counter() - t0 < 10  # a hang guard: no member is generated
    assert exc.value.source == spec and exc.value.field == field
    assert needle in exc.value.reason and "\n" not in str(exc.value)


def test_spec_built_in_python_is_checked_too():
    with pytest.raises(BadInputError, match="must be in 1 .."):
        FamilySpec("plates", n=10**12)
    with pytest.raises(BadInputError):
        FamilySpec("plates", n=3, seed=-1)
    assert FamilySpec("plates", n=2, seed=SEED_MAX - 1).seed == SEED_MAX - 1


def test_progress_is_reported_per_member():
    seen = []
    problems = family_problems("cylinders?n=3&seed=4", lambda i, n: seen.append((i, n)))
    assert [p.source for p in problems] == [f"family:cylinders#{s}" for s in (4, 5, 6)]
    assert seen == [(1, 3), (2, 3), (3, 3)]


# ----------------------------------------------------------------------------- rows


@pytest.mark.parametrize(
    ("spec", "field", "needle"),
    [
        ("family:rows?rows=0", "rows", "1 <= low <= high <= 4"),
        ("family:rows?rows=5", "rows", "1 <= low <= high <= 4"),
        ("family:rows?rows=4..2", "rows", "1 <= low <= high"),
        ("family:rows?rows=a..b", "rows", "must be an integer or a range"),
        ("family:rows?rows=2.5", "rows", "must be an integer or a range"),
        ("family:rows?targets=0", "targets", "must be in 1 .. 1000"),
        ("family:rows?targets=100000", "targets", "must be in 1 .. 1000"),
        ("family:rows?gap=1.0..1.5", "gap", "need low >= 1.18"),
        ("family:rows?n=0", "n", "must be in 1 .."),
        ("family:rows?holes=3", "holes", "known: n, gap, seed, rows, targets"),
        ("family:cylinders?rows=3", "rows", "unknown key (known: n, gap, seed)"),
        ("family:plates?targets=3", "targets", "unknown key"),
    ],
)
def test_bad_rows_specs_are_refused_at_once(spec, field, needle):
    test_bad_specs_are_refused_at_once(spec, field, needle)


def test_rows_spec_defaults_and_text_round_trip():
    spec = parse_family("family:rows")
    assert (spec.n, spec.gap, spec.rows, spec.targets, spec.seed) == (50, (1.2, 1.6), (3, 3), 50, 0)
    spec = parse_family("family:rows?n=5&rows=2..4&gap=1.3..1.5&targets=20&seed=7")
    assert (spec.rows, spec.gap, spec.targets) == ((2, 4), (1.3, 1.5), 20)
    assert spec.text == "rows?n=5&rows=2..4&gap=1.3..1.5&targets=20&seed=7"
    assert parse_family(spec.text) == spec
    assert parse_family("cylinders?n=3").text == "cylinders?n=3&gap=1.1..1.6&seed=0"


_PLACEHOLDER = (
    '[task]\nkind = "traverse"\ngoal = [0.0, 0.0, 0.9]\n\n'
    '[task.reference]\nkind = "planner"\nplanner = "rrtconnect"\n'
)


def _scene_problem(member):
    """The member's robot and posts with a placeholder task (the certifier's input),
    whatever the state of the reach task's parser."""
    from hrm_opt.problem.problem import parse_problem

    return parse_problem(member.text.split("[task]")[0] + _PLACEHOLDER, source="rows-scene")


@pytest.mark.parametrize(("seed", "rows"), [(0, 2), (1, 3), (2, 4)])
def test_rows_targets_are_reachable_at_the_margin_by_the_certifier(seed, rows):
    from hrm_opt.certify import Certifier
    from hrm_opt.problem.families import ROWS_MARGIN, ROWS_SLACK, rows_member

    member = rows_member(seed, gap=(1.2, 1.6), rows=rows, targets=50)
    assert member.targets.shape == (50, 3) and member.witness.shape == (50, 16)
    assert len(member.row_x) == rows and np.all((member.gaps >= 1.2) & (member.gaps <= 1.6))
    problem = _scene_problem(member)
    robot = problem.robot
    certifier = Certifier(problem, margin=ROWS_MARGIN)
    behind = member.row_x[-1] + 0.03 + robot.link_radius + ROWS_MARGIN
    for q, target, bound in zip(member.witness, member.targets, member.bound, strict=True):
        cert = certifier.check(q[None], goal=target, goal_tolerance=1e-9)
        assert cert.passed, cert.message
        assert cert.min_clearance_m >= ROWS_MARGIN + ROWS_SLACK - 1e-4
        # the generator's bound (axis to axis, less both radii) is the exact clearance here
        # (posts taller than the arm reaches), to coal's tolerance
        assert abs(cert.min_clearance_m - bound) < 1e-4 and bound >= ROWS_MARGIN + ROWS_SLACK
        assert target[0] >= behind  # behind the last row
    # the straight start goes through a post of the first row
    assert certifier.check(robot.neutral()[None]).min_clearance_m < -0.04
    # distinct targets
    gaps = np.linalg.norm(member.targets[:, None] - member.targets[None], axis=2)
    assert np.min(gaps + np.eye(50)) > 1e-3


def test_rows_members_are_reproducible_and_independent_of_n():
    from hrm_opt.problem.families import family_texts

    a = family_texts("rows?n=2&rows=2..3&targets=5&seed=11")
    b = family_texts("rows?n=1&rows=2..3&targets=5&seed=12")
    assert a[1] == b[0] and a[0][0] == "family:rows#11"
    assert a[0][1] != a[1][1]


def test_rows_members_parse_as_reach_problems():
    import hrm_opt.problem.problem as problem_module

    if not hasattr(problem_module, "ReachTask"):
        pytest.skip("the reach task kind is not in this tree")
    from hrm_opt.problem.families import rows_member

    (problem,) = family_problems("rows?n=1&rows=3&targets=20&seed=3")
    member = rows_member(3, (1.2, 1.6), (3, 3), 20)
    assert problem.task.kind == "reach" and problem.source == "family:rows#3"
    assert np.allclose(problem.task.targets, member.targets, atol=1e-6)
    assert not problem.robot.has_platform and problem.robot.nq == 16
    assert problem.task.margin == 5e-3 and problem.task.tolerance == 1e-3
    assert np.array_equal(problem.task.start, np.zeros(16))
    assert not any(problem.task.infeasible)
    assert len(problem.scene.obstacles) == len(member.posts)


def test_events_members_change_their_scene_before_the_second_row():
    from hrm_opt.problem.families import events_toml, family_problems, family_texts

    texts = family_texts("events?n=12&gap=1.3..1.6&seed=0")
    assert texts == family_texts("events?n=12&gap=1.3..1.6&seed=0")  # reproducible
    assert texts[:3] == family_texts("events?n=3&gap=1.3..1.6&seed=0")  # independent of n
    kinds = set()
    for p in family_problems("events?n=12&gap=1.3..1.6&seed=0"):
        (e,) = p.events
        assert 0.25 <= e.at_travel <= 0.50
        kinds.add(e.action)
        before, after = p.scene_at(e.at_travel - 1e-9), p.scene_at(e.at_travel)
        names = {o.name for o in after.obstacles} - {o.name for o in before.obstacles}
        if e.action == "add":
            assert names == {"debris"}
        else:  # a post beside the second row's gap, moved
            assert e.name in ("post_1_m0", "post_1_p0") and not names
            old = before.obstacles[before.index(e.name)]
            new = after.obstacles[after.index(e.name)]
            assert 0.015 <= np.linalg.norm(new.position - old.position) <= 0.06 + 1e-9
        assert p.known_from_start().scene.obstacles == after.obstacles
        assert not p.known_from_start().events
    assert kinds == {"add", "move"}
    assert "events_s3_g" in events_toml(3, 1.4)
