"""Interruptions (issue 12 §3): SIGINT / SIGTERM / SIGKILL leave no process and a consistent journal.

Each test starts ``python -m modrob_drake.cli ...`` as a subprocess, waits until
it is working (journal lines, worker processes, rendered surfaces), signals it,
and checks: exit code 130 (SIGINT) / 143 (SIGTERM), one line on stderr, no
descendant process alive 10 s later, and (optimise, study) that ``--resume``
then writes exactly the journal (and table) of an uninterrupted run.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from modrob_drake.cli import main

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")]

ROOT = Path(__file__).resolve().parents[1]
CATERPILLAR = str(ROOT / "systems" / "caterpillar_flat.yaml")
OPT = ["optimize", CATERPILLAR, "--budget", "6", "--duration", "0.5", "--holdout", "0",
       "--popsize", "4", "--quiet", "--no-recording"]


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            children.setdefault(int(stat[1]), []).append(int(d))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _alive(pids) -> list[int]:
    alive = []
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.append(p)
    return alive


def _start(argv: list[str]) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "modrob_drake.cli", *argv],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=ROOT)


def _wait_for(p: subprocess.Popen, ready, timeout: float = 120.0) -> set[int]:
    """Wait until ``ready()``; return the descendants seen meanwhile."""
    seen: set[int] = set()
    t0 = time.monotonic()
    while not ready():
        assert p.poll() is None, p.stderr.read()
        assert time.monotonic() - t0 < timeout, "the command never got going"
        seen |= _descendants(p.pid)
        time.sleep(0.1)
    return seen | _descendants(p.pid)


def _evaluations(out: Path) -> int:
    j = out / "journal.jsonl"
    return j.read_text().count('"kind":"evaluation"') if j.exists() else 0


def _stop(p: subprocess.Popen, sig: int, seen: set[int]) -> str:
    p.send_signal(sig)
    err = p.communicate(timeout=30)[1]
    deadline = time.monotonic() + 10
    while _alive(seen) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _alive(seen) == [], f"left behind: {_alive(seen)}"
    return err


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"),
                                             (signal.SIGTERM, 143, "terminated")])
def test_optimize_process_pool_stops_and_resumes_exactly(tmp_path, sig, code, word):
    out = tmp_path / "cut"
    p = _start(OPT + ["--executor", "process", "--workers", "2", "--out", str(out)])
    # working: two evaluations journaled and both workers started (no spawn under way)
    seen = _wait_for(p, lambda: _evaluations(out) >= 2 and len(_descendants(p.pid)) >= 3)
    err = _stop(p, sig, seen)
    assert p.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in err, err
    done = _evaluations(out)
    assert 2 <= done < 6
    # resume (serial here: same seed -> same journal on every executor) == uninterrupted
    assert main(OPT + ["--executor", "serial", "--resume", "--out", str(out)]) == 0
    assert main(OPT + ["--executor", "serial", "--out", str(tmp_path / "full")]) == 0
    assert (out / "journal.jsonl").read_text() == (tmp_path / "full" / "journal.jsonl").read_text()
    assert (out / "best.yaml").read_text() == (tmp_path / "full" / "best.yaml").read_text()


def test_workers_exit_when_the_parent_is_killed(tmp_path):
    out = tmp_path / "killed"
    p = _start(OPT + ["--executor", "process", "--workers", "2", "--out", str(out)])
    seen = _wait_for(p, lambda: _evaluations(out) >= 1 and len(_descendants(p.pid)) >= 3)
    p.kill()  # SIGKILL: no cleanup in the parent at all
    p.wait(timeout=10)
    deadline = time.monotonic() + 10
    while _alive(seen) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _alive(seen) == [], f"left behind: {_alive(seen)}"


STUDY = ["study", "--formations", "caterpillar-6", "--terrains", "flat", "--budget", "6",
         "--instances", "1", "--cross-instances", "0", "--duration", "0.5", "--no-recording",
         "--quiet"]


def test_study_sigterm_stops_its_workers_and_resumes_exactly(tmp_path):
    out = tmp_path / "study"
    p = _start(STUDY + ["--executor", "process", "--workers", "2", "--out", str(out)])
    cell = out / "cells" / "caterpillar-6__flat"
    seen = _wait_for(p, lambda: _evaluations(cell) >= 1 and len(_descendants(p.pid)) >= 3)
    err = _stop(p, signal.SIGTERM, seen)
    assert p.returncode == 143 and len(err.strip().splitlines()) == 1, err
    assert (out / "study.json").is_file() and not (cell / "cell.json").exists()
    assert main(STUDY + ["--executor", "serial", "--resume", "--out", str(out)]) == 0
    assert main(STUDY + ["--executor", "serial", "--out", str(tmp_path / "full")]) == 0
    full = tmp_path / "full" / "cells" / "caterpillar-6__flat"
    assert (cell / "journal.jsonl").read_text() == (full / "journal.jsonl").read_text()
    assert (out / "table.csv").read_text() == (tmp_path / "full" / "table.csv").read_text()


PAR = ["study", "--formations", "caterpillar-6,quadruped", "--terrains", "flat", "--budget",
       "6", "--instances", "1", "--cross-instances", "0", "--duration", "0.5",
       "--no-recording", "--quiet"]


def test_parallel_study_sigterm_stops_every_chain_and_resumes_exactly(tmp_path):
    """Two cells at once (two threads, a pool each): SIGTERM stops both pools, every
    journal stays consistent, and --resume gives the uninterrupted run's files."""
    out = tmp_path / "study"
    p = _start(PAR + ["--executor", "process", "--workers", "1", "--parallel-cells", "2",
                      "--out", str(out)])
    cells = [out / "cells" / f"{f}__flat" for f in ("caterpillar-6", "quadruped")]
    seen = _wait_for(p, lambda: all(_evaluations(c) >= 1 for c in cells)
                     and len(_descendants(p.pid)) >= 3)
    err = _stop(p, signal.SIGTERM, seen)
    assert p.returncode == 143 and len(err.strip().splitlines()) == 1, err
    assert "terminated" in err and "Traceback" not in err, err
    assert not any((c / "cell.json").exists() for c in cells)
    assert main(PAR + ["--executor", "serial", "--resume", "--out", str(out)]) == 0
    assert main(PAR + ["--executor", "serial", "--out", str(tmp_path / "full")]) == 0
    for c in cells:
        full = tmp_path / "full" / "cells" / c.name
        assert (c / "journal.jsonl").read_text() == (full / "journal.jsonl").read_text()
    assert (out / "table.csv").read_text() == (tmp_path / "full" / "table.csv").read_text()


def test_dataset_sigterm_leaves_no_staging_folder(tmp_path):
    out = tmp_path / "ds"
    p = _start(["perception", "dataset", "--surfaces", "40", "--seed", "3", "--width", "64",
                "--height", "48", "--quiet", "--out", str(out)])
    seen = _wait_for(p, lambda: out.is_dir() and any(out.glob(".modrob-staging-*/surface_*")))
    err = _stop(p, signal.SIGTERM, seen)
    assert p.returncode == 143 and len(err.strip().splitlines()) == 1, err
    assert not out.exists()  # created for the run, removed again: nothing half-written
    assert os.listdir(tmp_path) == []


#: Ray's own info-level log lines (its Python logger's, and its C++ core's, such as
#: the line saying it made an authentication token on a machine's first local Ray).
_RAY_INFO = re.compile(r"^(\d{4}-\d\d-\d\d [\d:,]+\tINFO \S+\.py:\d+ -- "
                       r"|\[\d{4}-\d\d-\d\d [\d:,]+ I \d+ \d+\] \S+\.cc:\d+: )")


def test_optimize_ray_sigterm_stops_the_actors(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    p = _start(OPT + ["--executor", "ray", "--workers", "2", "--out", str(out)])
    seen = _wait_for(p, lambda: _evaluations(out) >= 2)
    err = _stop(p, signal.SIGTERM, seen)
    assert p.returncode == 143, err
    ours = [ln for ln in err.strip().splitlines() if not _RAY_INFO.match(ln)]
    assert ours == ["modrob: terminated (SIGTERM); workers stopped"], err
