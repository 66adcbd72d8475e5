"""Output folders (modrob_drake.outdir): nothing lost, outputs all or nothing."""

import json
import os

import pytest

from modrob_drake.cli import main
from modrob_drake.outdir import MARKER, OutputDirError, check_dir, check_file, staged_dir


def test_foreign_file_refused_before_work_and_kept(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "thesis.txt").write_text("x")
    with pytest.raises(OutputDirError, match="thesis.txt.*--force"):
        with staged_dir(d, own=("a.txt",)) as tmp:
            raise AssertionError("never reached")  # pragma: no cover
    with staged_dir(d, own=("a.txt",), force=True) as tmp:
        (tmp / "a.txt").write_text("new")
    assert (d / "thesis.txt").read_text() == "x" and (d / "a.txt").read_text() == "new"
    assert json.loads((d / MARKER).read_text())["outputs"] == ["a.txt"]


def test_stale_own_outputs_removed_and_failure_changes_nothing(tmp_path):
    d = tmp_path / "d"
    with staged_dir(d) as tmp:
        (tmp / "a").write_text("1")
        (tmp / "b").write_text("1")
    with staged_dir(d) as tmp:          # recognised by the marker, b not written again
        (tmp / "a").write_text("2")
    assert sorted(os.listdir(d)) == [MARKER, "a"] and (d / "a").read_text() == "2"
    with pytest.raises(RuntimeError):
        with staged_dir(d) as tmp:
            (tmp / "a").write_text("3")
            raise RuntimeError("crash")
    assert sorted(os.listdir(d)) == [MARKER, "a"] and (d / "a").read_text() == "2"
    with pytest.raises(RuntimeError):   # a new folder is not left behind
        with staged_dir(tmp_path / "new") as tmp:
            raise RuntimeError("crash")
    assert not (tmp_path / "new").exists()


def test_own_names_match_files_not_folders(tmp_path):
    (tmp_path / "score.json").mkdir()
    with pytest.raises(OutputDirError, match="score.json"):
        check_dir(tmp_path, own=("score.json",))
    (tmp_path / "score.json").rmdir()
    (tmp_path / "score.json").write_text("{}")
    assert check_dir(tmp_path, own=("score.json",)) == tmp_path


def test_existing_file_and_readonly(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(OutputDirError, match="existing file"):
        check_dir(f)
    with pytest.raises(OutputDirError, match="existing folder"):
        check_file(tmp_path)
    with pytest.raises(OutputDirError, match="is a file"):
        check_file(f / "x.pt")
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(OutputDirError, match="not writable"):
                check_dir(ro / "sub")
        finally:
            ro.chmod(0o700)


def test_terrain_out_dot_and_rerun(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["terrain", "flat", "--out", "."]) == 0
    assert main(["terrain", "flat", "--out", "."]) == 0       # its own outputs: replaced
    assert sorted(os.listdir(tmp_path)) == [MARKER, "course.json", "meshes", "model.sdf"]
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["terrain", "flat", "--out", "."]) == 2
    assert "notes.txt" in capsys.readouterr().err and (tmp_path / "notes.txt").is_file()


def test_staged_files_appear_together_and_touch_nothing_else(tmp_path):
    """A journaled command's final outputs (a study's tables, policy, plots) appear
    together; its other entries (cells, journals) and others' files are never touched."""
    from modrob_drake.outdir import claim_dir, read_marker, staged_files

    own = ("cells/", "table.csv", "policy.yaml")
    out = claim_dir(tmp_path / "study", own=own, command="study")
    (out / "cells").mkdir()
    (out / "cells" / "c.json").write_text("cell")
    (out / "table.csv").write_text("old")  # an own name (an earlier version's output)
    with staged_files(out, own=own, command="study") as stage:
        (stage / "table.csv").write_text("a")
    assert (out / "table.csv").read_text() == "a"
    with pytest.raises(RuntimeError):
        with staged_files(out, own=own, command="study") as stage:
            (stage / "table.csv").write_text("b")
            (stage / "policy.yaml").write_text("b")
            raise RuntimeError("the plot failed")
    assert (out / "table.csv").read_text() == "a" and not (out / "policy.yaml").exists()
    with staged_files(out, own=own, command="study") as stage:
        (stage / "table.csv").write_text("c")
        (stage / "policy.yaml").write_text("c")
    assert (out / "table.csv").read_text() == (out / "policy.yaml").read_text() == "c"
    assert (out / "cells" / "c.json").read_text() == "cell"
    assert {"table.csv", "policy.yaml"} <= set(read_marker(out))
    (out / "mine.txt").write_text("a user's file")
    with pytest.raises(OutputDirError, match="mine.txt is in the way"):
        with staged_files(out, own=own, command="study") as stage:
            (stage / "table.csv").write_text("d")
            (stage / "mine.txt").write_text("d")
    assert (out / "mine.txt").read_text() == "a user's file"
    assert (out / "table.csv").read_text() == "c"  # checked before the first move
    assert not [p for p in out.iterdir() if p.name.startswith(".modrob-staging-")]
