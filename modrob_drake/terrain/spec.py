"""Courses from a declarative spec (YAML/JSON): a preset, or patches placed along x.

    preset: mixed          # a named preset (see PRESETS) or ladder level (stairs_up@0.08) ...
    seed: 3
    # ... or a list of patches, each the keyword arguments of its generator:
    patches:
      - {kind: planar, normal: [0, 0, 1], p1: [0, 0.5, 0], p2: [0, -0.5, 0],
         outline: [[1.0, 2.0], [0.0, 2.0]], height_amplitude: 0.02}
      - {kind: arc, a: 0.1, b: 0.4, length: 1.0, cut: 0.08}
      - {kind: stairs, direction: 1, width: 1.0, steps: 4, step_height: 0.02, step_depth: 0.2}
    start: 1.0             # where the first patch begins along x [m]
    gap: 0.3               # gap between patches [m]
    mu: 0.8
    end_on_top: true       # the route ends TOP_MARGIN before the last patch's end, as a
                           # climbing ladder level's does (default: the course's whole length)

With ``end_on_top`` a ladder level's instance can be written out with every
instance parameter chosen (``bench/instance_sweep.py``): e.g. ``stairs_up@0.08``
at seed 0 is ``patches: [{kind: stairs, direction: 1, width: 1.0, steps: 4,
step_height: 0.08, step_depth: 0.2, landing_depth: 1.0}]``, ``start: 1.0``,
``mu: 0.8``, ``end_on_top: true``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .course import Course
from .generators import arc_patch, planar_patch, stairs
from .layout import ending_on_top
from .presets import check_name, preset

GENERATORS = {"planar": planar_patch, "arc": arc_patch, "stairs": stairs}


def course_from_spec(spec: dict[str, Any]) -> Course:
    """Build a :class:`Course` from a spec mapping (see the module docstring)."""
    if not isinstance(spec, dict):
        raise ValueError(f"course spec must be a mapping; got {type(spec).__name__}")
    unknown = set(spec) - {"preset", "seed", "patches", "start", "gap", "mu", "end_on_top"}
    if unknown:
        raise ValueError(f"course spec: unknown keys {sorted(unknown)}")
    if "seed" in spec and (isinstance(spec["seed"], bool) or not isinstance(spec["seed"], int)
                           or spec["seed"] < 0):
        raise ValueError(f"course spec 'seed': must be an integer >= 0; got {spec['seed']!r}")
    for key in ("start", "gap", "mu"):
        v = spec.get(key, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or abs(v) == float("inf"):
            raise ValueError(f"course spec '{key}': must be a finite number; got {v!r}")
    if not isinstance(spec.get("end_on_top", False), bool):
        raise ValueError(f"course spec 'end_on_top': must be true or false; got "
                         f"{spec['end_on_top']!r}")
    if "preset" in spec:
        if "end_on_top" in spec:
            raise ValueError("course spec 'end_on_top': only with 'patches' (a preset "
                             "brings its own route)")
        if "patches" in spec:
            raise ValueError("course spec: give either 'preset' or 'patches', not both")
        try:
            check_name(spec["preset"])
        except ValueError as e:
            raise ValueError(f"course spec 'preset': {e}") from None
        return preset(spec["preset"], seed=int(spec.get("seed", 0)))
    patches = spec.get("patches")
    if not isinstance(patches, list) or not patches:
        raise ValueError("course spec 'patches': must be a non-empty list")
    built = []
    for i, p in enumerate(patches):
        if not isinstance(p, dict) or p.get("kind") not in GENERATORS:
            raise ValueError(f"course spec 'patches[{i}].kind': must be one of "
                             f"{sorted(GENERATORS)}; got {p.get('kind') if isinstance(p, dict) else p!r}")
        kwargs = {k: v for k, v in p.items() if k != "kind"}
        if "seed" in spec and "seed" not in kwargs and p["kind"] != "stairs":
            kwargs["seed"] = int(spec["seed"]) + i
        try:
            built.append(GENERATORS[p["kind"]](**kwargs))
        except (TypeError, ValueError) as e:
            raise ValueError(f"course spec 'patches[{i}]': {e}") from None
    place = ending_on_top if spec.get("end_on_top", False) else Course.along_x
    return place(built, start=float(spec.get("start", 1.0)), gap=float(spec.get("gap", 0.0)),
                 mu=float(spec.get("mu", 0.8)))


def load_course_spec(path: str | Path) -> Course:
    """Read a YAML (or JSON) course spec file and build its course."""
    from .._io import read_yaml_file

    return course_from_spec(read_yaml_file(path, "course spec file"))
