"""Depth-camera surface perception (SPEC §2, report §2).

Pure numpy/scipy/OpenCV cores, testable without a diagram:

- :mod:`.geometry` — depth image → world points (report eq. 1–2, pinhole and
  the report's angle-linear model), the D435 noise model, undistortion;
- :mod:`.surface` — L1 plane fit, edge points, profiles (eq. 3–9), features
  and the slope / height classification;
- :mod:`.evaluation` — confusion matrices, accuracy / recall / precision
  (eq. 10–12) and the report's Table 2.
"""

from modrob_drake.perception.evaluation import evaluate, plot_confusion, plot_table2_bars
from modrob_drake.perception.geometry import (
    d435_depth_noise,
    d435_depth_sigma,
    points_from_depth,
    undistort_depth,
    undistort_image,
)
from modrob_drake.perception.surface import (
    HEIGHT_TYPES,
    SLOPE_TYPES,
    SurfaceEstimate,
    calibrate_rules,
    classify,
    estimate_surface,
    fit_plane_l1,
    load_rules,
    surface_features,
)

__all__ = [
    "points_from_depth", "d435_depth_noise", "d435_depth_sigma", "undistort_depth",
    "undistort_image", "estimate_surface", "surface_features", "classify",
    "calibrate_rules", "load_rules", "fit_plane_l1", "SurfaceEstimate", "SLOPE_TYPES",
    "HEIGHT_TYPES", "evaluate", "plot_confusion", "plot_table2_bars",
]
