"""The chunk grid of ``simulate`` (``default_chunk``): 0.5 s, or 0.25 s where results need it."""

from __future__ import annotations

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.builder import build
from modrob_drake.early_stop import EarlyStop
from modrob_drake.simulate import CHUNK, FINE_CHUNK, default_chunk, simulate


def _caterpillar(route_end: float = 3.0) -> sc.Scenario:
    return sc.load_scenario(data=(
        "s:\n  formation: {preset: caterpillar-6}\n"
        "  controller: !IjspeertCpg {frequency: 1.0, amplitude: [0.5], phase_lag: 1.0}\n"
        f"  duration: 3.0\n  route: {{points: [[0, 0], [{route_end}, 0]]}}\n"))


def test_default_chunk_rules():
    assert default_chunk() == CHUNK == 0.5
    assert default_chunk(stop_at_route_end=True) == FINE_CHUNK == 0.25
    assert default_chunk(early_stop=EarlyStop(check_period=1.0)) == CHUNK
    assert default_chunk(early_stop=EarlyStop(check_period=0.75)) == FINE_CHUNK
    assert default_chunk(True, EarlyStop()) == FINE_CHUNK


def _figures(r) -> dict:
    return {k: v for k, v in r.summary().items()
            if k not in ("wall_time", "realtime_factor", "cpu_time")}


@pytest.mark.parametrize("open_loop", [True, False])
def test_the_chunk_grid_does_not_change_the_run(open_loop):
    """0.5 s chunks (the default), 0.25 s and 0.37 s: the same states and score, bit for bit."""
    s = _caterpillar()
    runs = [simulate(build(s, open_loop=open_loop), 2.6, progress=False, chunk=c)
            for c in (None, FINE_CHUNK, 0.37)]
    ref = runs[0]
    assert ref.sim_time == 2.6 and len(ref.state_t) == 131
    for r in runs[1:]:
        np.testing.assert_array_equal(r.state, ref.state)
        np.testing.assert_array_equal(r.com_p, ref.com_p)
        assert _figures(r) == _figures(ref)


def test_a_run_that_stops_at_the_route_end_keeps_the_fine_grid():
    s = _caterpillar(route_end=0.12)      # reached at t = 2.1 s
    r = simulate(build(s), 3.0, progress=False, stop_at_route_end=True)
    assert r.route_completed
    # The stop is the first 0.25 s boundary after the route's end, not a 0.5 s one.
    assert r.sim_time == pytest.approx(np.ceil(r.completion_time / FINE_CHUNK) * FINE_CHUNK)
    assert r.sim_time % CHUNK != 0.0


@pytest.mark.parametrize("chunk", [0.0, -0.25, float("nan"), "0.5"])
def test_a_bad_chunk_is_refused(chunk):
    with pytest.raises(ValueError, match="chunk"):
        simulate(build(_caterpillar()), 0.5, progress=False, chunk=chunk)
