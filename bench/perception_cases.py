"""The 24 point clouds of issue 15, classified by both plane-fit methods.

Eight surfaces made by the independent ray caster
(:func:`modrob_drake.perception.family.issue_cases`: floor, ramps 14° and 25°
(far), stairs 2 cm and 12 cm, arc hump 12 cm, floors with ±2 cm and ±8 cm
blocks), each from three yaws, with the D435 noise model (seeded), classified
by ``estimate_surface`` with the camera position, method "robust" and
"baseline". Prints one line per cloud and the both-correct count per method.

    python bench/perception_cases.py [--rules FILE]
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> int:
    from modrob_drake.perception.camera import D435Config
    from modrob_drake.perception.family import cast_depth, issue_cases
    from modrob_drake.perception.geometry import d435_depth_noise, points_from_depth
    from modrob_drake.perception.surface import estimate_surface

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rules", help="rules JSON (default: the package's)")
    args = ap.parse_args()
    config = D435Config()
    right = {"robust": 0, "baseline": 0}
    cases = issue_cases()
    for k, (name, surf) in enumerate(cases):
        depth, label = cast_depth(surf, config)
        noisy = d435_depth_noise(depth, np.random.default_rng([15, k]), **config.noise_kwargs())
        P = points_from_depth(noisy, config.camera_info(), surf.X_WC, mask=label == 1001)
        t = surf.truth
        row = [f"{name:18s} truth {t['slope_type']}/{t['height_type']}"]
        for method in right:
            e = estimate_surface(P, rules=args.rules, method=method,
                                 camera_position_W=surf.X_WC[:3, 3])
            ok = (e.slope_type, e.height_type) == (t["slope_type"], t["height_type"])
            right[method] += ok
            row.append(f"{method}: {e.slope_type}/{e.height_type} {e.slope_deg:5.1f}°"
                       f"{'' if ok else ' WRONG'}")
        print("  ".join(row))
    for method, n in right.items():
        print(f"{method}: {n} of {len(cases)} right in both groupings")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
