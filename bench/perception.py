"""Benchmark of the surface classifier (SPEC §2): geometric pipeline and rendering.

Prints, as JSON:

* ``geometric_ms``: time per 424×240 frame of the geometric pipeline —
  :func:`~modrob_drake.perception.points_from_depth` (pinhole, label mask) +
  :func:`~modrob_drake.perception.estimate_surface` (eq. 3–9 and the rules) —
  on the noisy frames of a dataset, best of ``--repeat`` runs per frame,
  then median / p95 / max over the frames (numpy on one core: the BLAS
  thread variables are set to 1 before numpy is imported); also split into
  ``backproject_ms`` and ``estimate_ms``, and for ``model="report"``;
  ``geometric_baseline_ms``: the same with ``method="baseline"`` (the
  report's eq. 4–9 plane); the robust method gets the camera position, as
  the classifier system passes it;
* ``render_ms``: per surface, building the scene's diagram (write the course,
  parse, label) and rendering one frame (depth, RGB, labels) — the first
  frame of a diagram — and re-rendering a frame from a new pose in the same
  diagram (``render_warm_ms``), over ``--render`` surfaces drawn with
  :func:`~modrob_drake.perception.dataset.sample_surface`.

Run: ``python bench/perception.py --data out/perception/eval --frames 200 --render 20``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max()), "n": int(a.size)}


def bench_geometric(data: Path, frames: int, repeat: int) -> dict:
    from modrob_drake.perception.geometry import points_from_depth
    from modrob_drake.perception.samples import list_samples, load_sample
    from modrob_drake.perception.surface import estimate_surface, load_rules

    rules = load_rules()
    files = list_samples(data)[:frames]
    out = {}
    for model, method in (("pinhole", "robust"), ("report", "robust"), ("pinhole", "baseline")):
        total, back, est = [], [], []
        for f in files:
            s = load_sample(f)
            mask = s["label"] == s["target_label"]
            bt, be = np.inf, np.inf
            for _ in range(repeat):
                t0 = time.perf_counter()
                P = points_from_depth(s["depth_noisy"], s["camera_info"], s["X_WC"],
                                      model=model, mask=mask)
                t1 = time.perf_counter()
                try:
                    estimate_surface(P, rules=rules, method=method,
                                     camera_position_W=s["X_WC"][:3, 3])
                except ValueError:
                    pass
                t2 = time.perf_counter()
                if t2 - t0 < bt + be:
                    bt, be = t1 - t0, t2 - t1
            total.append(1e3 * (bt + be))
            back.append(1e3 * bt)
            est.append(1e3 * be)
        key = ("geometric_report_model_ms" if model == "report" else
               "geometric_ms" if method == "robust" else "geometric_baseline_ms")
        out[key] = _stats(total)
        if model == "pinhole" and method == "robust":
            out["backproject_ms"] = _stats(back)
            out["estimate_ms"] = _stats(est)
    out["frame"] = list(load_sample(files[0])["depth"].shape[::-1])
    return out


def bench_render(n: int, seed: int) -> dict:
    from modrob_drake.perception.camera import D435Config
    from modrob_drake.perception.dataset import SceneRenderer, sample_surface

    config = D435Config()
    first, warm, build = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            s = sample_surface(seed, i)
            t0 = time.perf_counter()
            s.course.write(Path(tmp) / f"c{i}")
            r = SceneRenderer(Path(tmp) / f"c{i}", config)
            t1 = time.perf_counter()
            r.render(s.X_WC)
            t2 = time.perf_counter()
            X = s.X_WC.copy()
            X[0, 3] += 0.05
            r.render(X)
            t3 = time.perf_counter()
            build.append(1e3 * (t1 - t0))
            first.append(1e3 * (t2 - t1))
            warm.append(1e3 * (t3 - t2))
    return {"scene_build_ms": _stats(build), "render_first_ms": _stats(first),
            "render_warm_ms": _stats(warm),
            "per_surface_ms_median": float(np.median(np.add(build, first))),
            "resolution": [config.width, config.height]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="out/perception/eval", help="dataset folder")
    p.add_argument("--frames", type=int, default=200, help="frames for the geometric timing")
    p.add_argument("--repeat", type=int, default=3, help="runs per frame (best is kept)")
    p.add_argument("--render", type=int, default=20, help="surfaces for the render timing")
    p.add_argument("--seed", type=int, default=99, help="seed of the rendered surfaces")
    args = p.parse_args(argv)
    result: dict = {"load_average": list(os.getloadavg()), "threads": 1}
    if args.frames > 0:
        data = Path(args.data)
        if not (data / "manifest.json").is_file():
            print(f"bench/perception.py: {data} is not a dataset (make one with "
                  "`modrob perception dataset`)", file=sys.stderr)
            return 2
        result.update(bench_geometric(data, args.frames, max(1, args.repeat)))
    if args.render > 0:
        result.update(bench_render(args.render, args.seed))
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
