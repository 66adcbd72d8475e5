"""A real two-node Ray cluster on this machine: ``modrob optimize --executor ray --address``
gives the serial journal, also when the worker node dies mid-run (issue 16 §4).

The cluster is ours alone: its own temporary folder and free ports; it is
stopped by killing exactly its processes (found by that folder in their
command lines, and their descendants), never with a machine-wide ``ray stop``.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
RAY = Path(sys.executable).with_name("ray")

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not RAY.is_file(), reason="needs the ray CLI (the dev extra)")]


def _free_ports(n: int) -> list[int]:
    socks = []
    try:
        for _ in range(n):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _node_args(ports: list[int]) -> list[str]:
    """The ports of one node (every one chosen, so nothing clashes with another Ray here)."""
    names = ["--node-manager-port", "--object-manager-port", "--dashboard-agent-listen-port",
             "--dashboard-agent-grpc-port", "--metrics-export-port", "--runtime-env-agent-port"]
    args = [f"{n}={p}" for n, p in zip(names, ports)]
    return args + [f"--worker-port-list={','.join(map(str, ports[len(names):]))}",
                   "--num-cpus=1", "--object-store-memory=100000000", "--disable-usage-stats"]


def _cluster_processes(temp_dir: str) -> list:
    """Our cluster's processes: those naming ``temp_dir``, and all their descendants."""
    import psutil

    me = psutil.Process()
    mine = {me.pid} | {p.pid for p in me.parents()}  # never this test or its parents
    found = {}
    for p in psutil.process_iter(["cmdline"]):
        if p.pid in mine:
            continue
        try:
            if any(temp_dir in a for a in (p.info["cmdline"] or [])):
                found[p.pid] = p
                for c in p.children(recursive=True):
                    found[c.pid] = c
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    return list(found.values())


def _raylet(temp_dir: str, node_manager_port: int):
    for p in _cluster_processes(temp_dir):
        cmd = p.cmdline()
        if cmd and cmd[0].endswith("raylet") and \
                f"--node_manager_port={node_manager_port}" in cmd:
            return p
    raise AssertionError(f"no raylet with node manager port {node_manager_port}")


def _evaluating(raylet) -> bool:
    """Whether an actor of this node is running an evaluation now (Ray titles the
    process ``ray::_RayWorker.evaluate`` while it runs that method)."""
    import psutil

    for c in raylet.children(recursive=True):
        try:
            if any("_RayWorker.evaluate" in a for a in c.cmdline()):
                return True
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    return False


def _signal_all(procs: list, sig: int, timeout: float) -> list:
    """Send ``sig`` to every process; wait up to ``timeout`` s; those still alive."""
    import psutil

    for p in procs:
        try:
            p.send_signal(sig)
        except psutil.NoSuchProcess:
            pass
    return psutil.wait_procs(procs, timeout=timeout)[1]


def _kill_node(raylet) -> None:
    """The node dies: SIGKILL to its raylet and every process under it at once (its
    actor cannot finish the evaluation it is running and send the result)."""
    _signal_all([raylet, *raylet.children(recursive=True)], signal.SIGKILL, 10)


def _stop_cluster(temp_dir: str) -> None:
    alive = _signal_all(_cluster_processes(temp_dir), signal.SIGTERM, 5)
    _signal_all(alive, signal.SIGKILL, 10)


def _auth_env(temp_dir: str) -> dict:
    """Ray's token authentication (on by default in recent Ray): the cluster's own token,
    in its folder (never ``~/.ray``), for its nodes and for the driver that connects."""
    token = Path(temp_dir) / "auth_token"
    if not token.is_file():
        token.write_text(secrets.token_hex(32))
        token.chmod(0o600)
    return {"RAY_AUTH_TOKEN_PATH": str(token)}


@pytest.fixture
def ray_cluster():
    """``(address, temp_dir, worker node-manager port)`` of a head + one worker node, 1 CPU each."""
    temp_dir = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: Ray's socket paths
    env = dict(os.environ, **_auth_env(temp_dir), PYTHONPATH=str(REPO), MPLBACKEND="Agg",
               # Notice a dead node within ~2 s, not the default ~30 s.
               RAY_health_check_period_ms="500", RAY_health_check_timeout_ms="1000",
               RAY_health_check_failure_threshold="3")
    head_ports = _free_ports(18)
    worker_ports = _free_ports(16)
    address = f"127.0.0.1:{head_ports[0]}"
    try:
        subprocess.run([str(RAY), "start", "--head", f"--port={head_ports[0]}",
                        f"--temp-dir={temp_dir}", "--include-dashboard=false",
                        f"--dashboard-port={head_ports[1]}", *_node_args(head_ports[2:])],
                       env=env, check=True, capture_output=True, timeout=120)
        subprocess.run([str(RAY), "start", f"--address={address}", *_node_args(worker_ports)],
                       env=env, check=True, capture_output=True, timeout=120)
        yield address, temp_dir, worker_ports[0]
    finally:
        _stop_cluster(temp_dir)
        assert not _cluster_processes(temp_dir)
        shutil.rmtree(temp_dir, ignore_errors=True)


def _optimize(out: Path, *extra: str, temp_dir: str | None = None) -> subprocess.Popen:
    env = dict(os.environ, **(_auth_env(temp_dir) if temp_dir else {}), PYTHONPATH=str(REPO),
               MPLBACKEND="Agg")
    return subprocess.Popen(
        [sys.executable, "-m", "modrob_drake.cli", "optimize", "caterpillar_flat",
         "--optimizer", "cmaes", "--budget", "8", "--duration", "2", "--seed", "0",
         "--no-recording", "--quiet", "--out", str(out), *extra],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen, timeout: float = 300) -> str:
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    return err


def _evaluations(journal: Path) -> list[dict]:
    return [e for e in map(json.loads, journal.read_text().splitlines())
            if e["kind"] == "evaluation"]


def test_two_node_cluster_gives_the_serial_journal_also_when_a_node_dies(ray_cluster,
                                                                        tmp_path):
    address, temp_dir, worker_nm_port = ray_cluster
    t0 = time.monotonic()
    _finish(_optimize(tmp_path / "serial", "--executor", "serial"))
    serial = (tmp_path / "serial" / "journal.jsonl").read_text()

    _finish(_optimize(tmp_path / "ray", "--executor", "ray", "--address", address,
                      "--workers", "2", temp_dir=temp_dir))
    assert (tmp_path / "ray" / "journal.jsonl").read_text() == serial

    # Again, and kill the worker node while its actor is running an evaluation (not
    # merely once one is in the journal: that actor may have had no evaluation left).
    raylet = _raylet(temp_dir, worker_nm_port)
    journal = tmp_path / "killed" / "journal.jsonl"
    proc = _optimize(tmp_path / "killed", "--executor", "ray", "--address", address,
                     "--workers", "2", temp_dir=temp_dir)
    deadline = time.monotonic() + 180
    busy = False
    while time.monotonic() < deadline and proc.poll() is None and not busy:
        busy = _evaluating(raylet)
        time.sleep(0.01)
    n_before = len(_evaluations(journal)) if journal.is_file() else 0
    assert busy and proc.poll() is None and n_before < 8  # the kill lands mid-evaluation
    _kill_node(raylet)
    err = _finish(proc)
    assert "runs again on another actor" in err  # an evaluation was lost and re-run
    evals = _evaluations(journal)
    assert [e["index"] for e in evals] == list(range(8))  # each exactly once
    assert journal.read_text() == serial
    print(f"cluster test: {time.monotonic() - t0:.1f} s after the cluster started; "
          f"{n_before} evaluation(s) in before the kill")
