"""Boundary checks for array arguments (shape and finiteness), in one place."""

import numba
import numpy as np


def points(array, dim, name):
    """Return ``array`` as a float64 ``(N, dim)`` array or raise ``ValueError``.

    Parameters
    ----------
    array : array_like, shape (N, dim) or (dim,)
        The points. A single point of shape ``(dim,)`` is accepted and
        returned as ``(1, dim)``.
    dim : int
        Required number of columns.
    name : str
        Argument name for the error message.
    """
    a = np.asarray(array, dtype=np.float64)
    if a.ndim == 1 and a.shape[0] == dim:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != dim:
        raise ValueError(f"{name}: expected shape (N, {dim}), got {a.shape}")
    return a


def matrix(array, shape, name):
    """Return ``array`` as a float64 array of exactly ``shape`` or raise ``ValueError``."""
    a = np.asarray(array, dtype=np.float64)
    if a.shape != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {a.shape}")
    return a


@numba.njit(cache=True)
def _rigid_problem(T):
    """0 when ``T`` (4, 4) is a finite rigid transform, else what is wrong: 1 a non-finite
    entry, 2 the last row, 3 the rotation block (``np.allclose``'s tolerances: the last
    row to 1e-9 + 1e-5 |target|, ``R^T R`` to the identity to 1e-6 + 1e-5 |target|, and a
    determinant >= 0)."""
    for i in range(4):
        for j in range(4):
            if not np.isfinite(T[i, j]):
                return 1
    for j in range(4):
        target = 1.0 if j == 3 else 0.0
        if abs(T[3, j] - target) > 1e-9 + 1e-5 * target:
            return 2
    for i in range(3):
        for j in range(3):
            s = T[0, i] * T[0, j] + T[1, i] * T[1, j] + T[2, i] * T[2, j]
            target = 1.0 if i == j else 0.0
            if abs(s - target) > 1e-6 + 1e-5 * target:
                return 3
    det = (T[0, 0] * (T[1, 1] * T[2, 2] - T[1, 2] * T[2, 1])
           - T[0, 1] * (T[1, 0] * T[2, 2] - T[1, 2] * T[2, 0])
           + T[0, 2] * (T[1, 0] * T[2, 1] - T[1, 1] * T[2, 0]))
    return 3 if det < 0 else 0


def pose(array, name):
    """Return a 4x4 rigid transform as float64 or raise ``ValueError``.

    Checks the shape, the last row ``[0, 0, 0, 1]`` and that the rotation block
    is orthonormal with determinant +1 (to 1e-6), compiled: it runs on every pose a
    servo step passes between modules.
    """
    T = np.ascontiguousarray(matrix(array, (4, 4), name))
    problem = _rigid_problem(T)
    if problem == 1:
        raise ValueError(f"{name}: expected finite values, got {T!r}")
    if problem == 2:
        raise ValueError(f"{name}: expected last row [0, 0, 0, 1], got {T[3]}")
    if problem == 3:
        raise ValueError(f"{name}: rotation block is not a proper rotation")
    return T


def finite(value, shape, name):
    """``value`` as a finite float64 array of ``shape`` (``None`` = any length) or ValueError."""
    a = np.asarray(value, dtype=np.float64)
    ok = a.ndim == len(shape) and all(
        s is None or s == n for s, n in zip(shape, a.shape, strict=True))
    if not ok:
        dims = ["N" if s is None else str(s) for s in shape]
        want = f"({dims[0]},)" if len(dims) == 1 else "(" + ", ".join(dims) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite values, got non-finite entries")
    return a


def positive(value, name, unit):
    """``value`` as a float if finite and > 0, else ValueError naming ``name`` and ``unit``."""
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name}: expected a finite value > 0 {unit}, got {value}")
    return value
