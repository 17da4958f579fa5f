"""Target outlines and primitive meshes, in their own frames (m).

Planar targets lie in the plane ``z = 0`` of the object frame and face the
camera, which looks along ``+z`` (so a visible face's normal is ``-z``). With
the camera's rotation equal to the object's, object ``x`` is image right and
``y`` is image down.
"""

import mapbox_earcut
import numpy as np
from scipy.interpolate import BSpline

from vsreplay.geometry import _check


def rectangle_outline(width, height):
    """Corners of a ``width x height`` (m) rectangle centred on the origin, shape (4, 2).

    Order: top-left, top-right, bottom-right, bottom-left as seen by a camera
    aligned with the object frame (x right, y down).
    """
    w, h = width / 2.0, height / 2.0
    return np.array([[-w, -h], [w, -h], [w, h], [-w, h]])


def leaf_outline(length, width, serration=0.0, bend=0.1, rotation=0.0, n=1200):
    """A leaf outline: base at ``y = +length/2``, tip at ``y = -length/2``.

    The half-width along the midrib goes as ``sin(pi s)^0.75 (1 - 0.35 s)``
    (scaled to ``width / 2`` at its widest) with ``s`` from base (0) to tip
    (1), so the base is rounded and the tip
    pointed; ``serration`` adds teeth; ``bend`` curves the midrib sideways
    (fraction of the length); ``rotation`` (rad) turns the leaf about ``z``.

    Returns
    -------
    outline : ndarray, shape (n, 2), float64, m
        A simple closed polygon (first point not repeated), centred on its
        bounding box.
    """
    half = n // 2
    s = np.linspace(0.0, 1.0, half + 1)
    hw = np.sin(np.pi * s) ** 0.75 * (1.0 - 0.35 * s)
    hw = 0.5 * width * hw / hw.max()
    if serration > 0:
        hw = hw * (1.0 + serration * np.abs(np.sin(14 * np.pi * s)) * np.sin(np.pi * s))
    y = length * (0.5 - s)
    x_mid = bend * length * (np.sin(np.pi * s) ** 2) * (s - 0.2)
    right = np.column_stack([x_mid + hw, y])
    left = np.column_stack([x_mid - hw, y])[::-1]
    pts = np.vstack([right[:-1], left[:-1]])
    pts = pts - 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    c, si = np.cos(rotation), np.sin(rotation)
    return pts @ np.array([[c, si], [-si, c]])


def bspline_outline(control_points, n=1200):
    """Points on the closed cubic B-spline of the given control points.

    Parameters
    ----------
    control_points : array_like, shape (K, 2), m, K >= 4
    n : int
        Number of points, uniformly spaced in the spline parameter.

    Returns
    -------
    outline : ndarray, shape (n, 2), float64, m
    """
    P = _check.points(control_points, 2, "control_points")
    if len(P) < 4:
        raise ValueError(f"control_points: expected at least 4, got {len(P)}")
    k = 3
    K = len(P)
    coeffs = np.vstack([P, P[:k]])
    knots = np.arange(-k, K + k + 1, dtype=np.float64)
    spline = BSpline(knots, coeffs, k, extrapolate="periodic")
    return spline(np.linspace(0.0, K, n, endpoint=False))


def ellipse_outline(a, b, n=1200):
    """Points on the ellipse of semi-axes ``a`` (x) and ``b`` (y), m, centred on the origin.

    Returns
    -------
    outline : ndarray, shape (n, 2), float64, m
        Uniform in the angle parameter (``sample_closed_polygon`` makes it uniform in
        arc length), counter-clockwise from ``(a, 0)``.
    """
    if not (a > 0 and b > 0):
        raise ValueError(f"semi-axes: expected two positive lengths, got ({a}, {b})")
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.column_stack([a * np.cos(phi), b * np.sin(phi)])


def is_simple(outline):
    """Whether a closed polygon (N, 2) has no self-intersections (O(N^2) segment test)."""
    P = _check.points(outline, 2, "outline")
    n = len(P)
    a, b = P, np.roll(P, -1, axis=0)

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))
    i, j = i[keep], j[keep]
    d1 = orient(a[i], b[i], a[j])
    d2 = orient(a[i], b[i], b[j])
    d3 = orient(a[j], b[j], a[i])
    d4 = orient(a[j], b[j], b[i])
    return not np.any((d1 * d2 < 0) & (d3 * d4 < 0))


def sample_closed_polygon(outline, n):
    """Sample a closed polygon uniformly in arc length, keeping its vertices when few.

    Parameters
    ----------
    outline : array_like, shape (M, 2) or (M, 3)
        Vertices, first not repeated.
    n : int
        Number of samples (>= M when the vertices are to be kept).

    Returns
    -------
    samples : ndarray, shape (n, D), float64
        Each edge gets a number of samples proportional to its length (largest
        remainder, at least one: its start vertex), spaced evenly on the edge.
        For a polygon with M <= n / 4 vertices, every vertex is a sample.
    """
    P = np.asarray(outline, dtype=np.float64)
    if P.ndim != 2 or P.shape[0] < 3:
        raise ValueError(f"outline: expected (M >= 3, D), got {P.shape}")
    Q = np.roll(P, -1, axis=0)
    lengths = np.linalg.norm(Q - P, axis=1)
    total = lengths.sum()
    m = len(P)
    if m <= n // 4:
        share = lengths / total * n
        counts = np.maximum(np.floor(share).astype(int), 1)
        rest = n - counts.sum()
        order = np.argsort(-(share - np.floor(share)), kind="stable")
        counts[order[:rest]] += 1 if rest > 0 else 0
        out = [P[e] + np.outer(np.arange(c) / c, Q[e] - P[e]) for e, c in enumerate(counts)]
        return np.vstack(out)[:n]
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    t = np.arange(n) * (total / n)
    e = np.clip(np.searchsorted(cum, t, side="right") - 1, 0, m - 1)
    f = (t - cum[e]) / np.where(lengths[e] > 0, lengths[e], 1.0)
    return P[e] + f[:, None] * (Q[e] - P[e])


def planar_mesh(outline):
    """Triangulate a simple polygon in the plane ``z = 0``, faces towards ``-z``.

    Parameters
    ----------
    outline : array_like, shape (M, 2), m

    Returns
    -------
    vertices : ndarray, shape (M, 3), float64, m
    faces : ndarray, shape (F, 3), int64
    uv : ndarray, shape (M, 2), float64
        Texture coordinates over the bounding box (OpenGL: ``v`` up), so that
        texture row 0 lies at the smallest ``y`` (the top as seen by a camera
        aligned with the object frame) and column 0 at the smallest ``x``.
    """
    P = _check.points(outline, 2, "outline")
    idx = mapbox_earcut.triangulate_float64(P, np.array([len(P)], dtype=np.uint32))
    faces = np.asarray(idx, dtype=np.int64).reshape(-1, 3)
    if len(faces) != len(P) - 2:
        raise ValueError(f"outline: could not triangulate ({len(faces)} triangles for "
                         f"{len(P)} vertices); is the polygon simple?")
    faces = _orient_faces(np.column_stack([P, np.zeros(len(P))]), faces, [0.0, 0.0, -1.0])
    lo, hi = P.min(axis=0), P.max(axis=0)
    uv = (P - lo) / (hi - lo)
    uv[:, 1] = 1.0 - uv[:, 1]
    return np.column_stack([P, np.zeros(len(P))]), faces, uv


def _orient_faces(vertices, faces, normal):
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    flip = np.cross(b - a, c - a) @ np.asarray(normal) < 0
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return faces


def box_mesh(size):
    """An axis-aligned box centred on the origin with per-face UVs, shape (24, 3) vertices.

    Parameters
    ----------
    size : array_like, shape (3,), m

    Returns
    -------
    vertices : (24, 3) float64, faces : (12, 3) int64, uv : (24, 2) float64
        Outward-facing triangles; each face maps the whole texture.
    """
    half = 0.5 * _check.matrix(size, (3,), "size")
    verts, faces, uvs = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_ax, v_ax = [a for a in range(3) if a != axis]
            corners = []
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis] = sign * half[axis]
                p[u_ax] = du * half[u_ax]
                p[v_ax] = dv * half[v_ax]
                corners.append(p)
            base = len(verts)
            verts.extend(corners)
            uvs.extend([[0, 0], [1, 0], [1, 1], [0, 1]])
            normal = np.zeros(3)
            normal[axis] = sign
            f = np.array([[base, base + 1, base + 2], [base, base + 2, base + 3]])
            faces.extend(_orient_faces(np.array(verts), f, normal))
    return np.array(verts), np.array(faces, dtype=np.int64), np.array(uvs, dtype=np.float64)


def cylinder_mesh(radius, height, sections=48):
    """A closed cylinder along ``z`` centred on the origin, flat-shaded (unshared vertices).

    Returns
    -------
    vertices : (V, 3) float64, faces : (F, 3) int64
    """
    a = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    z0, z1 = -height / 2.0, height / 2.0
    tris = []
    for i in range(sections):
        j = (i + 1) % sections
        p0, p1 = ring[i], ring[j]
        q00, q10 = np.r_[p0, z0], np.r_[p1, z0]
        q01, q11 = np.r_[p0, z1], np.r_[p1, z1]
        tris += [[q00, q10, q11], [q00, q11, q01]]
        tris += [[np.r_[0.0, 0.0, z1], q01, q11], [np.r_[0.0, 0.0, z0], q10, q00]]
    V = np.array(tris).reshape(-1, 3)
    F = np.arange(len(V), dtype=np.int64).reshape(-1, 3)  # ring is counter-clockwise: outward
    return V, F


def sphere_mesh(radius, subdivisions=3):
    """An icosphere of the given radius (m), shape (V, 3) vertices and (F, 3) faces."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def disc_mesh(radius, sections=64):
    """A flat disc in ``z = 0`` facing ``-z``, shape (sections + 1, 3) vertices."""
    a = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    V = np.vstack([[0.0, 0.0, 0.0], np.column_stack([radius * np.cos(a), radius * np.sin(a),
                                                     np.zeros(sections)])])
    F = np.array([[0, 1 + i, 1 + (i + 1) % sections] for i in range(sections)], dtype=np.int64)
    return V, _orient_faces(V, F, [0.0, 0.0, -1.0])
