"""Shape and value checks shared by every public boundary."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from ofsmc.errors import ConfigError, ShapeError

FloatArray = NDArray[np.float64]


def as_vector(name: str, value: ArrayLike, size: int, *,
              error: type[Exception] = ShapeError) -> FloatArray:
    """Return ``value`` as a finite, contiguous float vector of length ``size``.

    Lists, tuples and arrays of any real dtype are accepted; the result may share memory with
    ``value`` when it already is a contiguous float array.

    Raises:
        ShapeError: wrong shape or not numbers, naming the argument, the expected and the found
            shape.
        error: (default ``ShapeError``) non-finite entries.
    """
    if np.iscomplexobj(value) or isinstance(value, str | bytes):
        raise ShapeError(f"{name}: expected {size} real numbers but found {_describe(value)}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ShapeError(
            f"{name}: expected {size} real numbers but found {_describe(value)} ({err})"
        ) from None
    if arr.shape != (size,):
        raise ShapeError(f"{name}: expected shape ({size},) but found {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name}: expected finite values but found {arr}")
    if not arr.flags.c_contiguous:
        arr = np.ascontiguousarray(arr)
    return arr


def _describe(value: Any) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text[:60]}{'…' if len(text) > 60 else ''}"


@njit(cache=True)
def _sample_code(x, limit):
    """0: finite and every |x_i| ≤ limit; 1: a non-finite entry; 2: an entry beyond the limit."""
    code = 0
    for i in range(x.size):
        v = x[i]
        if not math.isfinite(v):
            return 1
        if abs(v) > limit:
            code = 2
    return code


def as_sample(name: str, value: ArrayLike, size: int, limit: float, *, symbol: str = "x",
              rule: str = "") -> FloatArray:
    """A measurement for a controller: a finite float vector of length ``size`` with every
    ``|x_i| ≤ limit`` (one compiled check on the fast path of a float64 vector).

    Raises:
        ShapeError: wrong shape or not numbers.
        MeasurementError: a non-finite entry, or one beyond ``limit``.
    """
    from ofsmc.errors import MeasurementError

    if not (type(value) is np.ndarray and value.dtype == np.float64
            and value.shape == (size,) and value.flags.c_contiguous):
        value = as_vector(name, value, size, error=MeasurementError)
    code = _sample_code(value, float(limit))
    if code == 1:
        raise MeasurementError(f"{name}: expected finite values but found {value}")
    if code == 2:
        raise MeasurementError(f"{name}={value} is beyond the plausible range |{symbol}| ≤ "
                               f"{limit:g}" + (f" ({rule})" if rule else ""))
    return value


def finite_sq(x: FloatArray) -> bool:
    """Whether ``x`` is finite (and below 1e154: its square must not overflow), in one dot
    product."""
    return math.isfinite(float(x @ x))


def broadcast_vector(name: str, value: ArrayLike, size: int) -> FloatArray:
    """A scalar becomes ``size`` copies; a vector must have length ``size``."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    return as_vector(name, arr, size)


def as_gain_matrix(name: str, value: ArrayLike, size: int) -> FloatArray:
    """A scalar or vector becomes a diagonal matrix; a square matrix is kept.

    Returns a ``(size, size)`` float matrix.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.eye(size) * float(arr)
    if arr.ndim == 1:
        return np.diag(as_vector(name, arr, size))
    if arr.shape != (size, size):
        raise ShapeError(
            f"{name}: expected a scalar, shape ({size},) or ({size}, {size}) but found {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name}: expected finite values but found {arr}")
    return arr


def as_numbers(name: str, value: Any) -> FloatArray:
    """``value`` (a real number or a sequence of them) as a float array.

    Raises:
        ConfigError: text, a boolean, ``None``, complex or anything not numbers, naming the
            field and the value.
    """
    items = value if isinstance(value, list | tuple | np.ndarray) else [value]
    for x in np.ravel(np.asarray(items, dtype=object)):
        if isinstance(x, bool | np.bool_) or not isinstance(x, int | float | np.integer |
                                                              np.floating):
            raise ConfigError(f"{name}={value!r} must be a real number (or one per joint)")
    return np.asarray(value, dtype=float)


def require_positive(name: str, value: Any) -> None:
    """Raise ``ConfigError`` unless ``value`` is real numbers, every entry finite and > 0."""
    arr = as_numbers(name, value)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}={_fmt(value)} must be > 0 and finite")
    if not np.all(arr > 0):
        raise ConfigError(f"{name}={_fmt(value)} must be > 0")


def require_positive_definite(name: str, value: FloatArray) -> None:
    """Raise ``ConfigError`` unless the symmetric part of ``value`` is positive definite."""
    sym = 0.5 * (value + value.T)
    if np.min(np.linalg.eigvalsh(sym)) <= 0:
        raise ConfigError(f"{name}={_fmt(value)} must be positive definite")


def _fmt(value: Any) -> str:
    arr = np.asarray(value)
    if arr.ndim == 2 and np.allclose(arr, np.diag(np.diag(arr))):
        return f"diag({np.array2string(np.diag(arr), precision=4)})"
    if arr.ndim == 0:
        return f"{float(arr):g}"
    return np.array2string(arr, precision=4)
