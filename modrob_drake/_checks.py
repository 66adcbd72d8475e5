"""The small value checks, in one place (issue 17 §4).

Three families, each with its own message style (tests match the words):

* core checks (``real``, ``positive``, ``nonnegative``, ``finite``,
  ``vector``, ``matrix``, ``state``, ``period``) name a parameter and return
  the checked value: ``"tau must be a finite number > 0, got -1"``;
* value checks (``value_positive``, ``value_non_negative``, ``value_vector``),
  the terrain generators', name the parameter and its value:
  ``"a = 0.0: must be a finite number > 0"``;
* scenario-key checks (``fail``, ``key_positive``, ``key_non_negative``,
  ``key_finite_list``, ``key_int_at_least``) name a YAML key:
  ``"scenario key 'duration': must be a positive number; got -1"``.

Pure Python and numpy: imported by the numpy cores, the Drake systems, the
scenario, the module spec and the terrain generators alike. ``finite_array``
and ``real_number`` are the score's (:mod:`modrob_drake.metrics`): any shape,
and a ``numbers.Real`` (no strings), with their own words.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, NoReturn

import numpy as np

__all__ = ["fail", "finite", "finite_array", "key_finite_list", "key_int_at_least",
           "key_non_negative", "key_positive", "matrix", "nonnegative", "period", "positive",
           "real", "real_number", "state", "value_non_negative", "value_positive",
           "value_vector", "vector"]


# ----------------------------------------------------------------- core checks
def real(name: str, value) -> float:
    """``value`` as a float (not a bool); ValueError naming ``name``."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None


def positive(name: str, value) -> float:
    """A finite real number > 0."""
    v = real(name, value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def nonnegative(name: str, value) -> float:
    """A finite real number >= 0."""
    v = real(name, value)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def finite(name: str, value) -> float:
    """A finite real number."""
    v = real(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def real_number(name: str, value, *, positive: bool) -> float:
    """A finite ``numbers.Real`` (not a bool, not a string), > 0 if ``positive`` else >= 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not v > 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if not positive and v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def finite_array(name: str, value) -> np.ndarray:
    """A float array of any shape with only finite entries (a new array)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values (no NaN/inf)")
    return arr


def value_vector(name: str, value, size: int) -> np.ndarray:
    """``size`` finite numbers (any nesting, flattened) as a float array."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be {size} finite numbers") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {value!r}: must be {size} finite numbers")
    return arr


def value_positive(name: str, value) -> float:
    """A finite number > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a finite number > 0") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} = {value!r}: must be a finite number > 0")
    return v


def value_non_negative(name: str, value) -> float:
    """A finite number >= 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a finite number >= 0") from None
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} = {value!r}: must be a finite number >= 0")
    return v


def period(name: str, value) -> float:
    """A period [s]: a finite real number > 0 (a ``numbers.Real``, not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(value) or not value > 0.0:
        raise ValueError(f"{name} must be a finite number > 0 [s], got {value!r}")
    return float(value)


def vector(name: str, value, n: int | None = None, *, nonnegative: bool = False,
           broadcast: bool = False) -> np.ndarray:
    """A read-only float (n,) copy of ``value``; ValueError naming ``name``."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None
    if broadcast and a.ndim == 0 and n is not None:
        a = np.full(n, float(a))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    if n is not None and a.size != n:
        raise ValueError(f"{name} must have size {n}, got size {a.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a!r}")
    if nonnegative and np.any(a < 0.0):
        raise ValueError(f"{name} must be >= 0 everywhere, got {a!r}")
    a.setflags(write=False)
    return a


def _array(name: str, value, shape: tuple[int, ...], *, copy: bool) -> np.ndarray:
    shape = tuple(int(d) for d in shape)
    try:
        a = (np.array if copy else np.asarray)(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a!r}")
    return a


def matrix(name: str, value, n: int) -> np.ndarray:
    """A read-only finite (n, n) float copy of ``value``."""
    m = _array(name, value, (n, n), copy=True)
    m.setflags(write=False)
    return m


def state(name: str, value, size: int) -> np.ndarray:
    """A finite float state vector of shape ``(size,)`` (no copy if already one)."""
    return _array(name, value, (size,), copy=False)


# ----------------------------------------------------------------- scenario keys
def fail(key: str, value: Any, allowed: str) -> NoReturn:
    """Raise the scenario's error for ``key``: ``scenario key 'KEY': ALLOWED; got VALUE``."""
    raise ValueError(f"scenario key '{key}': {allowed}; got {value!r}")


def key_positive(key: str, value: Any) -> None:
    """Scenario key ``key`` holds a finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        fail(key, value, "must be a positive number")


def key_non_negative(key: str, value: Any) -> None:
    """Scenario key ``key`` holds a finite number >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < 0:
        fail(key, value, "must be a non-negative number")


def key_finite_list(key: str, values: Any, length: int | None = None) -> None:
    """Scenario key ``key`` holds a list of finite numbers (of ``length`` when given)."""
    if not isinstance(values, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in values):
        fail(key, values, "must be a list of finite numbers")
    if length is not None and len(values) != length:
        fail(key, values, f"must hold {length} numbers")


def key_int_at_least(key: str, value: Any, low: int) -> None:
    """Scenario key ``key`` holds an integer (not a bool) >= ``low``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        fail(key, value, f"must be an integer >= {low}")
