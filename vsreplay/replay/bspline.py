"""Closed (periodic) cubic B-spline contours and the affine shape space (seed paper, II-A).

A contour is ``r(s) = B(s) Q`` with ``N_B`` control points ``Q`` (N_B, 2) px
and the periodic cubic basis ``B(s) = [b_0(s) ... b_{N_B-1}(s)]`` (scipy's
B-spline machinery), ``s`` in ``[0, N_B)`` spans. The affine shape space of
Eq. (3) is ``Q = W X + Q*`` with ``X = [t_x, t_y, a_1 - 1, a_4 - 1, a_3, a_2]``:
``r(s) = A r*(s) + t``, ``A = [[a_1, a_2], [a_3, a_4]]``.
"""

import numpy as np
from scipy.interpolate import BSpline

DEGREE = 3


def basis_matrix(n_control, s, derivative=0):
    """Periodic cubic B-spline basis at parameters ``s``.

    Parameters
    ----------
    n_control : int
        Number of control points N_B (>= 4).
    s : array_like, shape (M,)
        Curve parameters in spans, taken modulo ``n_control``.
    derivative : int
        0 for the basis, 1 for its derivative d/ds.

    Returns
    -------
    B : ndarray, shape (M, N_B), float64
        Rows sum to 1 (partition of unity) for ``derivative = 0``, to 0 otherwise.
    """
    if n_control < DEGREE + 1:
        raise ValueError(f"n_control: expected >= {DEGREE + 1}, got {n_control}")
    s = np.mod(np.asarray(s, dtype=np.float64), n_control)
    knots = np.arange(-DEGREE, n_control + DEGREE + 1, dtype=np.float64)
    eye = np.eye(n_control)
    coeffs = np.vstack([eye, eye[:DEGREE]])  # periodic: the first DEGREE repeat
    spline = BSpline(knots, coeffs, DEGREE, extrapolate="periodic")
    if derivative:
        spline = spline.derivative(derivative)
    return spline(s)


class ClosedBSpline:
    """A closed cubic B-spline with ``n_control`` control points, sampled at ``n_samples``
    parameters evenly spaced over the curve.

    Attributes
    ----------
    B, dB : ndarray, shape (n_samples, n_control)
        Basis and its derivative at the sample parameters.
    """

    def __init__(self, n_control, n_samples):
        self.n_control = int(n_control)
        self.s = np.arange(n_samples) * (n_control / n_samples)
        self.B = basis_matrix(n_control, self.s)
        self.dB = basis_matrix(n_control, self.s, derivative=1)

    def points(self, Q):
        """Sample points (n_samples, 2) px of control points ``Q`` (n_control, 2)."""
        return self.B @ Q

    def normals(self, Q):
        """Unit normals (n_samples, 2) at the samples: the tangent turned by -90 deg
        (outward for a contour that runs clockwise in the image, i.e. counter-clockwise
        with y up)."""
        t = self.dB @ Q
        n = np.column_stack([t[:, 1], -t[:, 0]])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def fit(self, points, s=None):
        """Least-squares control points (n_control, 2) of a closed curve through ``points``.

        Parameters
        ----------
        points : ndarray, shape (M, 2), px
            Points along the contour in order, M >= n_control.
        s : ndarray, shape (M,), optional
            Their curve parameters; by default proportional to arc length.
        """
        P = np.asarray(points, dtype=np.float64)
        if s is None:
            seg = np.linalg.norm(np.diff(np.vstack([P, P[:1]]), axis=0), axis=1)
            s = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / seg.sum() * self.n_control
        A = basis_matrix(self.n_control, s)
        return np.linalg.lstsq(A, P, rcond=None)[0]


def shape_matrix(Q_template):
    """``W`` of Eq. (3), shape (2 N_B, 6), for template control points (N_B, 2).

    ``Q = W X + Q*`` with ``Q`` stacked as ``[Q_x; Q_y]``.
    """
    qx, qy = Q_template[:, 0], Q_template[:, 1]
    one, zero = np.ones_like(qx), np.zeros_like(qx)
    top = np.column_stack([one, zero, qx, zero, zero, qy])
    bottom = np.column_stack([zero, one, zero, qy, qx, zero])
    return np.vstack([top, bottom])


def affine_of(X):
    """``(A (2, 2), t (2,))`` of a shape-space vector ``X`` (6,)."""
    X = np.asarray(X, dtype=np.float64)
    return np.array([[1.0 + X[2], X[5]], [X[4], 1.0 + X[3]]]), X[:2].copy()


def shape_vector(A, t):
    """Inverse of :func:`affine_of`: ``X`` (6,) of an affine map ``x -> A x + t``."""
    return np.array([t[0], t[1], A[0, 0] - 1.0, A[1, 1] - 1.0, A[1, 0], A[0, 1]])


def point_jacobian(template_points):
    """``d r_i / d X`` for template points ``r*_i`` (M, 2): shape (M, 2, 6)."""
    x, y = template_points[:, 0], template_points[:, 1]
    J = np.zeros((len(x), 2, 6))
    J[:, 0, 0] = 1.0
    J[:, 1, 1] = 1.0
    J[:, 0, 2] = x
    J[:, 1, 3] = y
    J[:, 1, 4] = x
    J[:, 0, 5] = y
    return J
