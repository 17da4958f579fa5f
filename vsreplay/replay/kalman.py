"""Kalman filter as pure functions, with a thin stateful wrapper (as filterpy does), and the
AR(2) dynamics of the seed paper's Eq. (4)-(5) as corrected by ERRATA item 1.

AR(2), one dimension: ``x_k = a0 x_{k-1} + a1 x_{k-2} + b0 nu`` with
``a0 = 2 exp(-beta tau) cos(omega tau)``, ``a1 = -exp(-2 beta tau)`` and
``b0 = sqrt(1 - a1^2 - a0^2 - 2 a1 a0^2 / (1 - a1))``, so that the stationary
variance is 1 (scale ``nu`` by the RMS wanted). ``beta`` is a damping rate (1/s),
``omega`` an angular frequency (rad/s), ``tau`` the frame period (s).
"""

from dataclasses import dataclass

import numba
import numpy as np

from vsreplay.replay import robust


def ar2_coefficients(beta, omega, tau):
    """``(a0, a1, b0)`` of the AR(2) process (see the module docstring)."""
    if beta <= 0 or tau <= 0:
        raise ValueError(f"beta and tau must be > 0 (got {beta}, {tau}): the process must "
                         f"be stable for its stationary variance to exist")
    a0 = 2.0 * np.exp(-beta * tau) * np.cos(omega * tau)
    a1 = -np.exp(-2.0 * beta * tau)
    b0_sq = 1.0 - a1**2 - a0**2 - 2.0 * a1 * a0**2 / (1.0 - a1)
    return float(a0), float(a1), float(np.sqrt(max(b0_sq, 0.0)))


def ar2_model(blocks, tau):
    """State transition and process noise of a multi-dimensional AR(2) process.

    Parameters
    ----------
    blocks : sequence of (size, beta, omega, rms)
        Subspaces of the shape vector with their own dynamics (the seed paper:
        translation and deformation), in order.
    tau : float
        Frame period, s.

    Returns
    -------
    F : ndarray, shape (2d, 2d)
        For the state ``[X_k, X_{k-1}]``.
    Q : ndarray, shape (2d, 2d)
        Process noise covariance (only the ``X_k`` block is non-zero).
    """
    d = sum(b[0] for b in blocks)
    a0s, a1s, q = np.zeros(d), np.zeros(d), np.zeros(d)
    i = 0
    for size, beta, omega, rms in blocks:
        a0, a1, b0 = ar2_coefficients(beta, omega, tau)
        a0s[i:i + size], a1s[i:i + size], q[i:i + size] = a0, a1, (b0 * rms) ** 2
        i += size
    F = np.zeros((2 * d, 2 * d))
    F[:d, :d] = np.diag(a0s)
    F[:d, d:] = np.diag(a1s)
    F[d:, :d] = np.eye(d)
    Q = np.zeros((2 * d, 2 * d))
    Q[:d, :d] = np.diag(q)
    return F, Q


def predict(x, P, F, Q):
    """Kalman prediction: ``(F x, F P F^T + Q)``."""
    return F @ x, F @ P @ F.T + Q


def update(x, P, z, H, R):
    """Kalman update with measurements ``z = H x + noise(R)``.

    Parameters
    ----------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
    z : ndarray, shape (m,)
    H : ndarray, shape (m, n)
    R : ndarray, shape (m,) (independent measurements: variances) or (m, m)

    Returns
    -------
    x_post : ndarray, shape (n,)
    P_post : ndarray, shape (n, n)
    innovation : ndarray, shape (m,)
        ``z - H x``.
    nis : float
        Normalised innovation squared ``v^T S^-1 v`` (chi^2 with m dof when consistent).
    """
    R = np.diag(R) if np.ndim(R) == 1 else np.asarray(R)
    v = z - H @ x
    S = H @ P @ H.T + R
    PHt = P @ H.T
    K = np.linalg.solve(S, PHt.T).T  # P H^T S^-1 (S symmetric)
    x_post = x + K @ v
    I_KH = np.eye(len(x)) - K @ H
    P_post = I_KH @ P @ I_KH.T + K @ R @ K.T  # Joseph form: stays symmetric positive
    nis = float(v @ np.linalg.solve(S, v))
    return x_post, P_post, v, nis


def update_information(x, P, z, H, r):
    """The same update as :func:`update` for independent measurements (diagonal ``R =
    diag(r)``) in information form: O(n^3 + m n^2) instead of O(m^3), for many scalar
    measurements of a small state (the contour tracker's normals). Same returns."""
    f = np.ascontiguousarray
    x_post, P_post, v, nis = _update_information(
        f(x, dtype=np.float64), f(P, dtype=np.float64), f(z, dtype=np.float64),
        f(H, dtype=np.float64), f(r, dtype=np.float64))
    return x_post, P_post, v, float(nis)


@numba.njit(cache=True)
def _update_information(x, P, z, H, r):
    # compiled: the tracker runs it four times a frame on a 12-D state, where NumPy's
    # per-call overhead was most of its cost
    w = 1.0 / r
    v = z - H @ x
    HtW = H.T * w  # (n, m)
    P_post = np.linalg.inv(np.linalg.inv(P) + HtW @ H)
    P_post = 0.5 * (P_post + P_post.T)
    g = HtW @ v  # H^T R^-1 v
    x_post = x + P_post @ g
    nis = v @ (w * v) - g @ (P_post @ g)  # Woodbury: v^T S^-1 v
    return x_post, P_post, v, nis


def update_robust(x, P, z, H, sigma, tukey_c, iterations=3):
    """Kalman update with Tukey IRLS (independent measurements of standard deviation
    ``sigma``): after each update the residuals ``z - H x_post`` give Tukey weights
    (cut at ``tukey_c`` robust standard deviations, the scale from their median absolute
    deviation and at least ``sigma``), and the update is redone from ``(x, P)`` with the
    variances divided by the weights (the measurements past the cut dropped).

    Returns
    -------
    x_post, P_post : ndarray, (n,), (n, n)
    nis : float
        Of the last update.
    dof : int
        Measurements with a weight in the last update.
    """
    f = np.ascontiguousarray
    x_post, P_post, nis, dof = _update_robust(
        f(x, dtype=np.float64), f(P, dtype=np.float64), f(z, dtype=np.float64),
        f(H, dtype=np.float64), float(sigma), float(tukey_c), int(iterations))
    return x_post, P_post, float(nis), int(dof)


@numba.njit(cache=True)
def _update_robust(x, P, z, H, sigma, tukey_c, iterations):
    w = np.ones(len(z))
    x_post, P_post, nis, dof = x.copy(), P.copy(), 0.0, 0
    for _ in range(iterations):
        keep = w > 1e-6
        dof = int(np.sum(keep))
        x_post, P_post, _, nis = _update_information(
            x, P, z[keep], np.ascontiguousarray(H[keep]), sigma * sigma / w[keep])
        r = z - H @ x_post
        w = robust.tukey(r, tukey_c * robust.mad_scale(r, sigma))
    return x_post, P_post, nis, dof


@dataclass
class KalmanFilter:
    """Stateful wrapper around :func:`predict` and :func:`update`.

    Attributes
    ----------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
    F, Q : ndarray, shape (n, n)
        Transition and process noise.
    """

    x: np.ndarray
    P: np.ndarray
    F: np.ndarray
    Q: np.ndarray
    nis: float | None = None
    innovation: np.ndarray | None = None

    def predict(self):
        self.x, self.P = predict(self.x, self.P, self.F, self.Q)
        return self.x

    def update(self, z, H, R):
        """Update with ``R`` (m,) variances (information form) or (m, m)."""
        fn = update_information if np.ndim(R) == 1 else update
        self.x, self.P, self.innovation, self.nis = fn(self.x, self.P, z, H, R)
        return self.x
