"""Output files of the command line: refused before any work when they cannot be
written, saved to a named fallback when a write still fails after the work, written
whole or not at all (no temporary file left behind)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import pytest

from hrm_opt import _files
from hrm_opt.apps import cli, outputs
from hrm_opt.exceptions import BadInputError
from hrm_opt.result import Result, Status

from ..conftest import ROOT

SINE = str(ROOT / "problems" / "paper_sine.toml")
ENVELOPE = ["envelope", "--alpha-deg", "30", "--link-length", "0.1285", "--link-radius", "0.05"]

#: (subcommand and arguments, output option, name ending) for every output option
CASES = [
    (["solve", SINE, "--method", "geometric"], "--json", "json"),
    (["solve", SINE, "--method", "geometric", "--timing"], "--csv", "csv"),
    (["solve", SINE, "--method", "geometric", "--timing"], "--npz", "npz"),
    (["view", SINE], "--html", "html"),
    (ENVELOPE, "--json", "json"),
    (ENVELOPE, "--plot", "png"),
    (["report", "results.sqlite"], "--csv", "csv"),
    (["report", "results.sqlite"], "--plot", "png"),
    (["bench", "--quick"], "--json", "json"),
    (["model", "generate"], "--output", "urdf"),
]


def _readonly_folder(tmp_path: Path) -> Path | None:
    """A folder no file can be created in: a chmod 555 folder for a normal user; for
    root (whom permission bits do not stop) /sys, where not even root can create a
    file; None if there is none."""
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        return ro
    sys_fs = Path("/sys")
    if sys_fs.is_dir() and outputs.probe_folder(sys_fs) is not None:
        return sys_fs
    return None


@pytest.fixture
def readonly_folder(tmp_path):
    ro = _readonly_folder(tmp_path)
    if ro is None:  # pragma: no cover - root without a read-only file system
        pytest.skip("no folder here is read-only for this user")
    yield ro
    if ro.is_relative_to(tmp_path):
        ro.chmod(0o755)


@pytest.fixture
def no_work(monkeypatch):
    """Every function that does a command's work raises: a refused output must stop the
    command before any of them is called."""

    def work(*args, **kwargs):
        raise AssertionError("work started although an output cannot be written")

    for target in (
        "hrm_opt.methods.solve",
        "hrm_opt.problem.problem.load_problem",
        "hrm_opt.apps.viewer.view_results",
        "hrm_opt.apps.bench.run_benchmarks",
        "hrm_opt.geometry.pipeline.summarize",
        "hrm_opt.apps.batch.cli.ResultStore",
        "hrm_opt.robot.urdf.hrm_urdf",
    ):
        monkeypatch.setattr(target, work)


def _path(kind: str, tmp_path: Path, ro: Path | None, ext: str) -> Path:
    if kind == "missing folder":
        return tmp_path / "no" / "such" / f"x.{ext}"
    if kind == "read-only folder":
        return ro / f"x.{ext}"
    folder = tmp_path / "a_folder"
    folder.mkdir()
    return folder


NEEDLE = {
    "missing folder": "does not exist",
    "read-only folder": "cannot write in the folder",
    "folder path": "is a folder",
}


@pytest.mark.parametrize("kind", list(NEEDLE))
@pytest.mark.parametrize(("argv", "option", "ext"), CASES, ids=[f"{c[0][0]} {c[1]}" for c in CASES])
def test_unwritable_output_refused_before_any_work(
    tmp_path, monkeypatch, capsys, no_work, kind, argv, option, ext
):
    ro = None
    if kind == "read-only folder":
        ro = _readonly_folder(tmp_path)
        if ro is None:  # pragma: no cover
            pytest.skip("no folder here is read-only for this user")
    monkeypatch.chdir(tmp_path)
    path = _path(kind, tmp_path, ro, ext)
    before = sorted(tmp_path.rglob("*"))
    code = cli.main([*argv, option, str(path)])  # no_work: nothing else is called
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert "Traceback" not in err and out == ""
    assert option in lines[0] and str(path) in lines[0] and NEEDLE[kind] in lines[0]
    assert sorted(tmp_path.rglob("*")) == before  # nothing made, no temporary file
    if ro is not None and ro.is_relative_to(tmp_path):
        ro.chmod(0o755)


def test_read_only_existing_file_and_folder_for_model_write(tmp_path, readonly_folder, capsys):
    assert cli.main(["model", "write", str(readonly_folder / "models")]) == 2
    line = capsys.readouterr().err.strip()
    assert "cannot write in the folder" in line and len(line.splitlines()) == 1
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert cli.main(["model", "write", str(a_file / "models")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_same_file_for_two_options_and_bad_plot_format(tmp_path, capsys, no_work):
    same = str(tmp_path / "out")
    argv = ["solve", SINE, "--method", "geometric", "--timing", "--json", same, "--csv", same]
    assert cli.main(argv) == 2
    assert "--json writes to the same file" in capsys.readouterr().err
    assert cli.main([*ENVELOPE, "--plot", str(tmp_path / "e.docx")]) == 2
    err = capsys.readouterr().err
    assert "cannot write .docx files" in err and "png" in err


# ---------------------------------------------------------------- a write failing late
@pytest.mark.parametrize("kind", ["missing folder", "folder path"])
def test_result_saved_to_a_fallback_when_the_write_fails_after_the_solve(
    tmp_path, monkeypatch, capsys, kind
):
    """The check passes (the folder is removed, say, during the solve): the summary is
    printed, the result goes to a named fallback file, the exit status is 1."""
    monkeypatch.setattr(outputs, "check_outputs", lambda *a, **k: {})
    monkeypatch.chdir(tmp_path)
    target = _path(kind, tmp_path, None, "json")
    code = cli.main(["solve", SINE, "--method", "geometric", "--json", str(target)])
    out, err = capsys.readouterr()
    assert code == 1
    assert "status       success" in out  # the summary is there
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"--json {target}: not written" in lines[0] and "saved as " in lines[0]
    saved = Path(lines[0].split("saved as ")[1].split(" instead")[0])
    assert saved.parent == tmp_path and saved.name.startswith(("x-saved-", "a_folder-saved-"))
    assert saved.suffix == ".json" and f"result       {saved}" in out
    r = Result.from_dict(json.loads(saved.read_text()))
    assert r.success and r.problem == "paper_sine"
    assert not [p for p in tmp_path.rglob("*.tmp")]


def test_fallback_goes_to_the_temporary_folder_when_the_current_one_is_read_only(
    tmp_path, readonly_folder, monkeypatch
):
    monkeypatch.chdir(readonly_folder)
    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    saved = outputs.save_output(
        tmp_path / "gone" / "r.json", "--json", lambda p: _files.atomic_write_text(p, "{}")
    )
    assert not saved.ok and saved.path is not None and saved.path.parent == temp
    assert saved.path.read_text() == "{}"
    assert "No such file or directory" in saved.message and str(saved.path) in saved.message


def test_no_fallback_possible_is_said(tmp_path, monkeypatch):
    def fail(path):
        raise OSError(28, "No space left on device")

    monkeypatch.chdir(tmp_path)
    saved = outputs.save_output(tmp_path / "r.json", "--json", fail)
    assert saved.path is None and "No space left on device" in saved.message
    assert "no fallback file could be written either" in saved.message


# ---------------------------------------------------------------- atomic writes
def test_atomic_write_leaves_no_temporary_file(tmp_path):
    folder = tmp_path / "a_folder"
    folder.mkdir()
    with pytest.raises(IsADirectoryError):
        _files.atomic_write_text(folder, "x")
    target = tmp_path / "keep.txt"
    target.write_text("old")

    def broken(fh):
        fh.write(b"half")
        raise RuntimeError("writer failed")

    with pytest.raises(RuntimeError):
        _files.atomic_write(target, broken)
    assert target.read_text() == "old"
    with pytest.raises(FileNotFoundError):
        _files.atomic_write_text(tmp_path / "missing" / "x", "x")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a_folder", "keep.txt"]
    _files.atomic_write_text(tmp_path / "new.txt", "new")
    mode = (tmp_path / "new.txt").stat().st_mode & 0o777
    assert mode == 0o666 & ~_files._UMASK  # as open() would make it, not mkstemp's 0600


def test_result_save_into_a_folder_path_leaves_no_tmp(tmp_path):
    """Result.save used to leave ``<name>.tmp`` behind when the target was a folder."""
    folder = tmp_path / "r.json"
    folder.mkdir()
    with pytest.raises(IsADirectoryError):
        Result(problem="p", method="m", status=Status.SUCCESS).save(folder)
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_check_writable_accepts_what_can_be_written(tmp_path):
    assert outputs.check_writable(tmp_path / "new.json", "--json") == tmp_path / "new.json"
    existing = tmp_path / "old.json"
    existing.write_text("{}")
    assert outputs.check_writable(existing, "--json") == existing
    assert existing.read_text() == "{}"  # not truncated by the check
    assert list(tmp_path.iterdir()) == [existing]  # the probe file is gone
    with pytest.raises(BadInputError, match="empty file name"):
        outputs.check_writable("", "--json")


def test_check_writable_with_a_folder_the_caller_makes(tmp_path):
    """Scripts that make their output folder (``scripts/compare.py --out``) accept a
    missing one that can be made, and refuse one under a file."""
    new = tmp_path / "new" / "sub" / "c.json"
    assert outputs.check_writable(new, "--out", make_folder=True) == new
    assert not (tmp_path / "new").exists()  # nothing made by the check
    (tmp_path / "file").write_text("x")
    with pytest.raises(BadInputError, match="is a file, not a folder"):
        outputs.check_writable(tmp_path / "file" / "c.json", "--out", make_folder=True)
