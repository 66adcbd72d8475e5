"""CMA-ES restart strategies on Rastrigin in the unit cube (issue 14 §4): cmaes vs ipop vs bipop.

    python bench/cma_restarts.py [--dims 2,4] [--budget 1500] [--seeds 0-29]

Rastrigin ``10 d + Σ (x² − 10 cos 2πx)`` with ``x = 10.24 (u − 0.37)``: the
cube [0, 1]^d maps onto about [−3.8, 6.5]^d, optimum 0 at u = 0.37, start
u = 0.9. For each dimension and seed, each optimiser of
:func:`modrob_drake.optimize.minimize` gets the same budget and seed. Prints
JSON: per optimiser the mean and median best value, how many seeds reached
< 1e-3, and per restart strategy how many seeds it beat / lost to ``cmaes``
(today's restarts: same λ). No simulation: a few seconds per 10 seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from modrob_drake.optimize import minimize  # noqa: E402

NAMES = ("cmaes", "ipop", "bipop")


def rastrigin(d: int, c: float = 0.37):
    """Batch Rastrigin over the unit cube (module docstring)."""
    def f(U):
        X = 10.24 * (np.asarray(U) - c)
        return 10 * d + (X ** 2 - 10 * np.cos(2 * np.pi * X)).sum(axis=1)
    return f


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-", 1)
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",") if s.strip()]


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dims", default="2,4")
    p.add_argument("--budget", type=int, default=1500)
    p.add_argument("--seeds", default="0-29", help="A-B or a comma list")
    args = p.parse_args(argv)
    seeds = _seeds(args.seeds)
    out: dict = {"budget": args.budget, "seeds": [seeds[0], seeds[-1]], "dims": {}}
    for d in (int(x) for x in args.dims.split(",")):
        f = rastrigin(d)
        best = {k: np.array([minimize(k, f, np.full(d, 0.9), args.budget, seed=s).best_f
                             for s in seeds]) for k in NAMES}
        res = {k: {"mean": float(v.mean()), "median": float(np.median(v)),
                   "solved": int((v < 1e-3).sum())} for k, v in best.items()}
        for k in ("ipop", "bipop"):
            res[k]["better_than_cmaes"] = int((best[k] < best["cmaes"] - 1e-9).sum())
            res[k]["worse_than_cmaes"] = int((best[k] > best["cmaes"] + 1e-9).sum())
        out["dims"][str(d)] = res
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
