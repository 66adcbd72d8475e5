"""Watching a run: live Meshcat, the recording's camera and colours, summary.png (issue 16 §1)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from modrob_drake.builder import camera_framing
from modrob_drake.cli import main

REPO = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


def test_every_run_writes_summary_png(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "--duration", "0.5", "--out", str(out), "--quiet",
                 "--no-recording"]) == 0
    png = out / "summary.png"
    assert png.read_bytes()[:8] == PNG
    import matplotlib.image

    img = matplotlib.image.imread(png)
    assert img.shape[0] >= 500 and img.shape[1] >= 900
    assert img[..., :3].std() > 0.05  # something is drawn, not a blank canvas


def test_realtime_rate_must_be_positive(tmp_path, capsys):
    assert main(["run", "--meshcat", "--realtime-rate", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--realtime-rate must be positive" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("route", [[[0, 0, 0], [2, 0, 0]],
                                   [[0, 0, 0], [10, 0, 0.4], [10, 8, 0.4]]])
def test_initial_camera_frames_the_route(route):
    route = np.asarray(route, dtype=float)
    camera, target = camera_framing(route)
    lo, hi = route.min(axis=0), route.max(axis=0)
    assert np.all(target[:2] >= lo[:2]) and np.all(target[:2] <= hi[:2])
    assert camera[2] > target[2]  # from above
    d = np.linalg.norm(camera - target)
    # The whole route lies within Meshcat's 75° field of view from the camera.
    view = (target - camera) / d
    for p in route:
        ray = p - camera
        angle = np.degrees(np.arccos(np.dot(ray, view) / np.linalg.norm(ray)))
        assert angle < 37.5
    assert 1.0 <= d < 2.0 * max(1.0, np.linalg.norm(hi[:2] - lo[:2]))  # not the 200 m ground


def test_patches_are_coloured_by_group(tmp_path):
    from modrob_drake.terrain import preset
    from modrob_drake.terrain.course import GROUP_COLORS

    course = preset("mixed", seed=0)
    sdf = course.write(tmp_path / "c").read_text()
    groups = {None if p.group is None else tuple(p.group) for p in course.patches}
    assert len(groups) >= 2
    for g in groups:
        c = " ".join(f"{v:.3g}" for v in GROUP_COLORS[g])
        assert f"<diffuse>{c}</diffuse>" in sdf


@pytest.mark.slow
def test_meshcat_serves_the_viewer_while_the_run_runs(tmp_path):
    out = tmp_path / "o"
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "modrob_drake.cli", "run", "--meshcat",
                             "--duration", "5", "--out", str(out), "--quiet"], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        deadline = time.monotonic() + 120
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("Meshcat: "):
                url = line.split()[1]
        assert url is not None and url.startswith("http://"), proc.stderr.read()
        with urllib.request.urlopen(url, timeout=10) as resp:
            status, page = resp.status, resp.read()
        assert proc.poll() is None  # answered while the run was running
        assert status == 200 and b"<html" in page.lower()
        rest, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "5.0 s simulated" in rest
    assert (out / "recording.html").stat().st_size > 100_000
    assert (out / "summary.png").read_bytes()[:8] == PNG


def test_recording_opens_on_the_route_with_the_route_drawn(tmp_path):
    """The recording's commands (msgpack, base64 in the HTML): camera target, route line."""
    import base64
    import re

    msgpack = pytest.importorskip("msgpack")
    out = tmp_path / "o"
    assert main(["run", "--duration", "0.3", "--out", str(out), "--quiet"]) == 0
    html = (out / "recording.html").read_text()
    commands = [msgpack.unpackb(base64.b64decode(c), raw=False, strict_map_key=False)
                for c in re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"',
                                    html)]
    targets = [c["value"] for c in commands if c.get("type") == "set_target"]
    assert targets, "no camera target in the recording"
    x, y_up, minus_y = targets[-1]  # three.js is y-up: (x, z, -y) of Drake's world
    from modrob_drake.builder import build
    from modrob_drake.scenario import default_scenario

    _, target = camera_framing(build(default_scenario()).route_W)
    np.testing.assert_allclose([x, -minus_y, y_up], target, atol=0.05)
    assert any(c.get("type") == "set_object" and c.get("path") == "/drake/route"
               for c in commands)
