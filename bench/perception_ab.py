"""Interleaved A/B timing of the per-frame geometric pipeline between two checkouts (issue 15 §6).

Per frame of a dataset, ``points_from_depth`` (pinhole, label mask) +
``estimate_surface`` (as ``bench/perception.py``'s ``geometric_ms``; the
robust method gets the camera position) runs best of ``--repeat`` for each
(checkout, method) — robust and baseline — in two worker processes that never
run at once, in alternating order from frame to frame, so that a loaded
machine's changing speed hits every variant alike. Prints JSON: per variant
the median and p95 of the wall time (``perf_counter``) and of the thread's
CPU time (``thread_time``: less sensitive to the other processes), how
many frames got the same group in both checkouts, and the load average.

A checkout from before the robust method (e.g. the commit issue 15's 3.9 ms
was measured on, ``git worktree add --detach OLD 637e11f``) has only the
report's pipeline (eqs. 4–9, no ``method``/``camera_position_W`` keywords, the
samples reader in ``perception.dataset``): both of its variants then run that
one pipeline, and ``pipelines`` in the JSON says so.

    python bench/perception_ab.py --data DIR [--a /work/main] [--b .] [--frames 150] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

WORKER = r'''
import os, sys, time, json
for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[v] = "1"
import numpy as np
import inspect
from modrob_drake.perception.geometry import points_from_depth
try:
    from modrob_drake.perception.samples import list_samples, load_sample
except ImportError:  # a checkout from before the samples module
    from modrob_drake.perception.dataset import list_samples, load_sample
from modrob_drake.perception.surface import estimate_surface, load_rules
rules = load_rules()
has_method = "method" in inspect.signature(estimate_surface).parameters
print(json.dumps(has_method), flush=True)
files = list_samples(sys.argv[1])
cache = {}
for line in sys.stdin:
    i, method, rep = line.split()
    i, rep = int(i), int(rep)
    if i not in cache:
        cache = {i: load_sample(files[i])}
    s = cache[i]
    mask = s["label"] == s["target_label"]
    wall = cpu = np.inf
    grp = None
    for _ in range(rep):
        c0, t0 = time.thread_time(), time.perf_counter()
        P = points_from_depth(s["depth_noisy"], s["camera_info"], s["X_WC"], model="pinhole",
                              mask=mask)
        try:
            kw = (dict(method=method, camera_position_W=s["X_WC"][:3, 3]) if has_method
                  else {})
            grp = list(estimate_surface(P, rules=rules, **kw).group)
        except ValueError:
            grp = None
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.thread_time() - c0)
    print(json.dumps([wall * 1e3, cpu * 1e3, grp]), flush=True)
'''


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="dataset folder")
    ap.add_argument("--a", default="/work/main", help="first checkout (its repository root)")
    ap.add_argument("--b", default=str(Path(__file__).resolve().parents[1]),
                    help="second checkout (default: this one)")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    data = str(Path(args.data).resolve())
    trees = {"a": str(Path(args.a).resolve()), "b": str(Path(args.b).resolve())}
    procs = {k: subprocess.Popen(
        [sys.executable, "-c", WORKER, data], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        text=True, cwd=Path(data).parent,      # not a checkout: PYTHONPATH decides the code
        env=dict(os.environ, PYTHONPATH=root, PYTHONDONTWRITEBYTECODE="1"))
        for k, root in trees.items()}
    pipelines = {k: "robust, baseline" if json.loads(p.stdout.readline()) else
                 "only the report's (eqs. 4-9) for both" for k, p in procs.items()}
    keys = [(k, m) for k in trees for m in ("robust", "baseline")]
    wall = {f"{k}:{m}": [] for k, m in keys}
    cpu = {key: [] for key in wall}
    grp = {key: [] for key in wall}
    for i in range(args.frames):
        for k, m in (keys if i % 2 == 0 else keys[::-1]):
            procs[k].stdin.write(f"{i} {m} {args.repeat}\n")
            procs[k].stdin.flush()
            w, c, g = json.loads(procs[k].stdout.readline())
            wall[f"{k}:{m}"].append(w)
            cpu[f"{k}:{m}"].append(c)
            grp[f"{k}:{m}"].append(g)
    for p in procs.values():
        p.stdin.close()
        p.wait()

    def stats(v):
        return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))}

    out = {"trees": trees, "pipelines": pipelines, "frames": args.frames,
           "wall_ms": {k: stats(v) for k, v in wall.items()},
           "cpu_ms": {k: stats(v) for k, v in cpu.items()},
           "same_group": {m: int(sum(x == y for x, y in zip(grp[f"a:{m}"], grp[f"b:{m}"])))
                          for m in ("robust", "baseline")},
           "load_average": list(os.getloadavg())}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
