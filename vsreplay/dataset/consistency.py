"""The meaning checks of a dataset's validation: poses, projections, homographies, flags."""

from pathlib import Path

import numpy as np

from vsreplay.dataset.format import FLAG_BITS, OCCLUDED, OUTSIDE
from vsreplay.dataset.manifest import truth_columns
from vsreplay.errors import DatasetError

#: Largest distance between a stored pixel position (corner, point, contour sample,
#: reference sample) and the projection it must equal, px.
PROJECTION_TOL_PX = 1e-6
#: Largest distance between reference-view points mapped through the stored ``H`` and
#: through the plane homography recomputed from the poses, px.
HOMOGRAPHY_TOL_PX = 1e-6
#: Largest ``|H_22 - 1|`` (unitless).
HOMOGRAPHY_NORM_TOL = 1e-12
#: Largest error of a stored point depth ``point{i}_z``, m.
DEPTH_TOL_M = 1e-9
#: Largest error of a pose entry (rotation entries unitless, translations m): of
#: ``R^T R = I``, of ``obj2cam = cam2world^-1 obj2world`` and of the reference pose.
POSE_TOL = 1e-9
#: Largest error of ``t_s = frame / fps``, s.
TIME_TOL_S = 1e-9
#: Largest difference between a fraction and the count it is the share of (unitless).
FRACTION_TOL = 1e-12
#: Largest distance of a planar target's contour sample from its plane, m.
PLANE_TOL_M = 1e-9
#: Reference-view points on which ``H`` is compared (evenly spaced contour samples).
HOMOGRAPHY_POINTS = 64
#: Contour samples checked at a time (bounds the memory of the frame-by-frame checks).
CHUNK_SAMPLES = 4096
#: Truth rows checked at a time (bounds the temporaries of the vectorised checks).
ROW_BLOCK = 128
#: Bytes of ``uv.npy`` mapped at a time (whole frames; at least one).
WINDOW_BYTES = 4 << 20


def _rotation_error(R):
    """``max |R^T R - I|`` (unitless) and ``det R`` of (..., 3, 3) rotations."""
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    return err, np.linalg.det(R)


def _inverse(T):
    """Inverse of rigid transforms (..., 3, 4) or (..., 4, 4), as (..., 4, 4)."""
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros((*T.shape[:-2], 4, 4))
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ t[..., None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def _full(T):
    """(..., 3, 4) -> (..., 4, 4)."""
    out = np.zeros((*T.shape[:-2], 4, 4))
    out[..., :3, :] = T[..., :3, :]
    out[..., 3, 3] = 1.0
    return out


def _num(x):
    """A number as Python prints a float (shortest round-trip form)."""
    return repr(float(x))


def _pixel(u, v):
    return f"({u:.6f}, {v:.6f}) px"


def _window(array, start, count):
    """Frames ``start .. start + count - 1`` of a memory-mapped ``.npy`` array, in a
    mapping of their own (unmapped when dropped)."""
    item = array.shape[1:]
    frame_bytes = array.dtype.itemsize * int(np.prod(item))
    return np.memmap(array.filename, array.dtype, "r", offset=array.offset + start * frame_bytes,
                     shape=(count, *item))


def _frames(uv, flags, per):
    """``(i, uv[i], flags[i])`` for every frame, mapped ``per`` frames at a time: the
    pages read are unmapped with their window, so the resident memory stays flat in the
    arrays' size (a whole-file mapping keeps every page read resident until the end)."""
    T = uv.shape[0]
    for start in range(0, T, per):
        count = min(per, T - start)
        wuv, wflags = _window(uv, start, count), _window(flags, start, count)
        for k in range(count):
            yield start + k, wuv[k], wflags[k]
        del wuv, wflags


class _TruthChecks:
    """The state of one validation and the checks of its meaning: items 1 and 4 to 7 of
    :mod:`vsreplay.dataset.validate` (whose ``_Validation`` adds the files' checks)."""

    def __init__(self, ds):
        self.ds = ds
        self.root = Path(ds.path)
        self.m = ds.manifest
        self.mpath = self.root / "manifest.json"
        self.tpath = self.root / "truth.parquet"
        self.T, self.N = ds.n_frames, ds.n_samples
        cam = ds.camera
        self.fx, self.fy, self.cx, self.cy = cam.fx, cam.fy, cam.cx, cam.cy
        self.W, self.H = cam.width, cam.height
        t = self.m["target"]
        self.planar = t["planar"]
        self.obj2world = np.array(t["obj2world"], dtype=np.float64)
        self.corners = None if t["corners_obj_m"] is None else np.array(t["corners_obj_m"])
        self.points = None if t["points_obj_m"] is None else np.array(t["points_obj_m"])
        self.ref_cam2world = np.array(self.m["reference"]["cam2world"], dtype=np.float64)
        self.residuals = {"projection_px": 0.0, "homography_px": 0.0, "depth_m": 0.0,
                          "pose": 0.0, "time_s": 0.0, "fraction": 0.0, "plane_m": 0.0}

    def fail(self, message):
        raise DatasetError(message)

    def _note(self, kind, values):
        values = np.asarray(values, dtype=np.float64)
        if values.size:
            self.residuals[kind] = max(self.residuals[kind], float(np.max(values)))

    # ------------------------------------------------------------------ geometry

    def project(self, S, T):
        """Pixels (K, 2) and depths (K,) of object-frame points S (K, 3) through obj2cam
        T (3, 4) or (4, 4), exactly as the generator computes them."""
        p = S @ T[:3, :3].T + T[:3, 3]
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[:, 0] / z + self.cx
            v = self.fy * p[:, 1] / z + self.cy
        return np.stack([u, v], axis=1), z

    def project_many(self, S, T):
        """Pixels (n, K, 2) and depths (n, K) of S (K, 3) through poses T (n, 3, 4)."""
        p = np.einsum("nij,kj->nki", T[:, :3, :3], S) + T[:, None, :3, 3]
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[..., 0] / z + self.cx
            v = self.fy * p[..., 1] / z + self.cy
        return np.stack([u, v], axis=-1), z

    def in_image(self, uv):
        u, v = uv[..., 0], uv[..., 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (u < self.W - 0.5) & (v >= -0.5) & (v < self.H - 0.5)

    # ------------------------------------------------------------------ 1. manifest

    def manifest(self):
        m, t, mp = self.m, self.m["target"], self.mpath
        self._rigid(self.obj2world, "target.obj2world")
        self._rigid(self.ref_cam2world, "reference.cam2world")
        if m["stereo"] is not None:
            r2l = np.array(m["stereo"]["right2left"], dtype=np.float64)
            want = np.eye(4)
            want[0, 3] = m["stereo"]["baseline_m"]
            err = np.abs(r2l - want).max()
            self._note("pose", err)
            if not err <= POSE_TOL:
                self.fail(f"{mp}: field 'stereo.right2left': expected the right camera at "
                          f"+stereo.baseline_m on x, {want.tolist()}, found {r2l.tolist()}")
            self.right2left = r2l
        self.ref_obj2cam = _inverse(self.ref_cam2world) @ self.obj2world
        if self.planar:
            plane = t["plane_obj"]
            n = np.array(plane["normal"], dtype=np.float64)
            scale = np.linalg.norm(n)
            self.plane_n, self.plane_d = n / scale, float(plane["offset_m"]) / scale
            R, tr = self.ref_obj2cam[:3, :3], self.ref_obj2cam[:3, 3]
            self.ref_n = R @ self.plane_n
            self.ref_d = self.plane_d + float(self.ref_n @ tr)
            if not abs(self.ref_d) > 1e-9:
                self.fail(f"{mp}: field 'reference.cam2world': the reference camera lies in "
                          f"the target plane (distance {self.ref_d:g} m); expected it off "
                          f"the plane")

    def _rigid(self, T, field):
        err, det = _rotation_error(T[:3, :3])
        last = np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max()
        self._note("pose", max(err, last))
        if not (err <= POSE_TOL and last <= POSE_TOL and det > 0):
            self.fail(f"{self.mpath}: field '{field}': expected a rigid transform (rotation "
                      f"block orthonormal to {POSE_TOL:g}, det +1, last row [0, 0, 0, 1]), "
                      f"found {T.tolist()}")

    # ------------------------------------------------------------------ 4. arrays

    def arrays(self):
        N = self.N
        self.samples = self.ds.npy("contours/samples_obj.npy", (N, 3))
        self.ref_uv = self.ds.npy("contours/reference_uv.npy", (N, 2))
        self.uv, self.flags = self.ds.contours()
        where = self.root / "contours/samples_obj.npy"
        for j in range(0, N, CHUNK_SAMPLES):
            S = np.asarray(self.samples[j:j + CHUNK_SAMPLES])
            bad = ~np.isfinite(S).all(axis=1)
            if bad.any():
                k = int(np.argmax(bad))
                self.fail(f"{where}: sample {j + k}: expected finite (x, y, z) m, found "
                          f"{S[k].tolist()}")
            if self.planar:
                dist = np.abs(S @ self.plane_n - self.plane_d)
                self._note("plane_m", dist)
                if not dist.max() <= PLANE_TOL_M:
                    k = int(np.argmax(dist))
                    self.fail(f"{where}: sample {j + k}: {S[k].tolist()} m is {dist[k]:.3g} m "
                              f"from the target plane (target.plane_obj); expected on it "
                              f"(tolerance {PLANE_TOL_M:g} m)")
        if self.planar:
            idx = np.unique(np.linspace(0, N - 1, min(N, HOMOGRAPHY_POINTS)).astype(int))
            self.h_points, _ = self.project(np.asarray(self.samples[idx]), self.ref_obj2cam)

    # ------------------------------------------------------------------ 5, 6. truth

    def truth(self):
        table = self.ds.truth()
        where = self.tpath
        T = self.T
        frame = table["frame"].to_numpy()
        if not np.array_equal(frame, np.arange(T)):
            i = int(np.argmax(frame != np.arange(T)))
            self.fail(f"{where}: column 'frame': row {i}: expected {i} (0..{T - 1} in order), "
                      f"found {frame[i]}")
        t_s = table["t_s"].to_numpy(dtype=np.float64)
        self._finite(table, where)
        err = np.abs(t_s - np.arange(T) / self.ds.fps)
        self._note("time_s", err)
        if not err.max() <= TIME_TOL_S:
            i = int(np.argmax(~(err <= TIME_TOL_S)))
            self.fail(f"{where}: column 't_s': frame {i}: {_num(t_s[i])} s, expected frame / fps "
                      f"= {_num(i / self.ds.fps)} s (fps {self.ds.fps:g}, tolerance "
                      f"{TIME_TOL_S:g} s)")

        columns = {c: table[c].to_numpy() for c in table.columns}
        self.table_obj2cam = np.empty((T, 3, 4))
        for a in range(0, T, ROW_BLOCK):  # temporaries bounded whatever the frame count
            b = min(T, a + ROW_BLOCK)
            self.table_obj2cam[a:b] = self.rows(
                lambda c, a=a, b=b: columns[c][a:b], b - a,
                lambda c: f"{where}: column '{c}'", lambda i, a=a: f"frame {a + i}")
        self.table = table

    def _finite(self, table, where):
        for c in table.columns:
            col = table[c].to_numpy()
            if col.dtype != np.float64:
                continue
            bad = ~np.isfinite(col)
            if bad.any():
                i = int(np.argmax(bad))
                self.fail(f"{where}: column '{c}': frame {i}: expected a finite value, found "
                          f"{col[i]}")

    def reference(self):
        ref = self.m["reference"]["truth"]
        where = f"{self.mpath}: field 'reference.truth"
        cols = [c for c in truth_columns(self.m) if c not in ("frame", "t_s")]
        for c in cols:
            x = ref[c]
            if not isinstance(x, bool) and not np.isfinite(x):
                self.fail(f"{where}.{c}': expected a finite value, found {x}")

        c2w = np.array([[ref[f"cam2world_{i}{j}"] for j in range(4)] for i in range(3)])
        err = np.abs(c2w - self.ref_cam2world[:3]).max()
        self._note("pose", err)
        if not err <= POSE_TOL:
            self.fail(f"{where}.cam2world_ij': expected reference.cam2world "
                      f"{self.ref_cam2world[:3].tolist()}, found {c2w.tolist()} (tolerance "
                      f"{POSE_TOL:g})")

        def get(c):
            return np.array([ref[c]])

        self.rows(get, 1, lambda c: f"{where}.{c}'", lambda i: "the reference view")

    def rows(self, get, n, col, label):
        """Checks of n truth rows (the table, or the reference view's row); ``get(c)``
        gives column c as an array of n values, ``col(c)`` and ``label(i)`` name a column
        and a row in messages. Returns obj2cam (n, 3, 4)."""
        for c in ("occluded_fraction", "inview_fraction", "visible_fraction"):
            x = get(c).astype(np.float64)
            bad = ~((x >= 0) & (x <= 1))
            if bad.any():
                i = int(np.argmax(bad))
                self.fail(f"{col(c)}: {label(i)}: expected a fraction in [0, 1], found {x[i]}")
        for flag, c, rule, test in (
                ("flag_occluded_half", "occluded_fraction", "> 0.5", lambda x: x > 0.5),
                ("flag_out_of_view_half", "inview_fraction", "< 0.5", lambda x: x < 0.5)):
            f, want = get(flag).astype(bool), test(get(c).astype(np.float64))
            if not np.array_equal(f, want):
                i = int(np.argmax(f != want))
                self.fail(f"{col(flag)}: {label(i)}: expected {bool(want[i])} ({c} "
                          f"{get(c)[i]} {rule}), found {bool(f[i])}")
        c2w = self._pose(get, "cam2world")
        o2c = self._pose(get, "obj2cam")
        for name, T in (("cam2world", c2w), ("obj2cam", o2c)):
            err, det = _rotation_error(T[:, :3, :3])
            self._note("pose", err)
            bad = ~((err <= POSE_TOL) & (det > 0))
            if bad.any():
                i = int(np.argmax(bad))
                self.fail(f"{col(name + '_ij')}: {label(i)}: expected a rotation block "
                          f"(orthonormal to {POSE_TOL:g}, det +1), found "
                          f"{T[i, :3, :3].tolist()} (|R^T R - I| = {err[i]:.3g}, det "
                          f"{det[i]:.6g})")
        want = (_inverse(c2w) @ self.obj2world)[:, :3]
        err = np.abs(o2c - want).max(axis=(1, 2))
        self._note("pose", err)
        if not err.max() <= POSE_TOL:
            i = int(np.argmax(~(err <= POSE_TOL)))
            self.fail(f"{col('obj2cam_ij')}: {label(i)}: expected cam2world^-1 obj2world = "
                      f"{want[i].tolist()}, found {o2c[i].tolist()} ({err[i]:.3g} apart, "
                      f"tolerance {POSE_TOL:g})")
        if self.corners is not None:
            self._projections(get, col, label, o2c, self.corners, "corner", "",
                              "target.corners_obj_m")
        if self.points is not None:
            inside, visible = self._projections(get, col, label, o2c, self.points, "point",
                                                "", "target.points_obj_m")
            if self.m["stereo"] is not None:
                o2r = (_inverse(self.right2left) @ _full(o2c))[:, :3]
                self._projections(get, col, label, o2r, self.points, "point", "_r",
                                  "target.points_obj_m")
            if not self.planar:
                self._point_fractions(get, col, label, inside, visible)
        if self.planar:
            self._homography(get, col, label, o2c)
        return o2c

    def _pose(self, get, prefix):
        return np.stack([np.stack([get(f"{prefix}_{i}{j}").astype(np.float64)
                                   for j in range(4)], axis=-1) for i in range(3)], axis=-2)

    def _projections(self, get, col, label, o2c, X, name, side, field):
        """Stored ``{name}{k}_u/v{side}`` (and ``_z``, ``_visible`` for points) against the
        projection of X (K, 3) through o2c; returns (inside, visible) (n, K) for points."""
        uv, z = self.project_many(X, o2c)
        camera = "the right camera (stereo.right2left)" if side else "obj2cam"
        for k in range(len(X)):
            cu, cv = f"{name}{k}_u{side}", f"{name}{k}_v{side}"
            behind = ~(z[:, k] > 1e-3)
            if behind.any():
                i = int(np.argmax(behind))
                self.fail(f"{col(cu)}: {label(i)}: {field}[{k}] is at depth {z[i, k]:.6g} m "
                          f"through {camera}; expected in front of the camera (> 0.001 m)")
            su, sv = get(cu).astype(np.float64), get(cv).astype(np.float64)
            d = np.hypot(su - uv[:, k, 0], sv - uv[:, k, 1])
            self._note("projection_px", d)
            if not d.max() <= PROJECTION_TOL_PX:
                i = int(np.argmax(~(d <= PROJECTION_TOL_PX)))
                self.fail(f"{col(cu)}, {cv}: {label(i)}: {_pixel(su[i], sv[i])}, expected the "
                          f"projection of {field}[{k}] through {camera} and camera.K, "
                          f"{_pixel(*uv[i, k])}: {d[i]:.3g} px apart (tolerance "
                          f"{PROJECTION_TOL_PX:g} px)")
        if name != "point":
            return None, None
        stored = np.stack([np.stack([get(f"point{k}_u{side}"), get(f"point{k}_v{side}")],
                                    axis=-1) for k in range(len(X))], axis=1).astype(np.float64)
        inside = self.in_image(stored)
        visible = np.stack([get(f"point{k}_visible{side}").astype(bool)
                            for k in range(len(X))], axis=1)
        for k in range(len(X)):
            cz = f"point{k}_z{side}"
            sz = get(cz).astype(np.float64)
            err = np.abs(sz - z[:, k])
            self._note("depth_m", err)
            if not err.max() <= DEPTH_TOL_M:
                i = int(np.argmax(~(err <= DEPTH_TOL_M)))
                self.fail(f"{col(cz)}: {label(i)}: {_num(sz[i])} m, expected the depth of "
                          f"{field}[{k}] through {camera}, {_num(z[i, k])} m (tolerance "
                          f"{DEPTH_TOL_M:g} m)")
            bad = visible[:, k] & ~inside[:, k]
            if bad.any():
                i = int(np.argmax(bad))
                self.fail(f"{col(f'point{k}_visible{side}')}: {label(i)}: true, but the point "
                          f"{_pixel(*stored[i, k])} is outside the {self.W}x{self.H} image; "
                          f"expected false")
        return inside, visible

    def _point_fractions(self, get, col, label, inside, visible):
        P = inside.shape[1]
        n_in, n_vis = inside.sum(axis=1), visible.sum(axis=1)
        n_hidden_in = (inside & ~visible).sum(axis=1)  # inside but not visible: hidden
        checks = (("inview_fraction", n_in / P, n_in / P, "points inside the image"),
                  ("visible_fraction", n_vis / P, n_vis / P, "points visible"),
                  ("occluded_fraction", n_hidden_in / P, (n_hidden_in + P - n_in) / P,
                   "points hidden (inside the image and not visible, plus any outside)"))
        for c, lo, hi, what in checks:
            x = get(c).astype(np.float64)
            err = np.maximum(lo - x, x - hi).clip(0)
            self._note("fraction", err)
            if not err.max() <= FRACTION_TOL:
                i = int(np.argmax(~(err <= FRACTION_TOL)))
                want = f"{_num(lo[i])}" if lo[i] == hi[i] else f"in [{_num(lo[i])}, {_num(hi[i])}]"
                self.fail(f"{col(c)}: {label(i)}: {_num(x[i])}, expected the share of {what} of "
                          f"the {P} target points, {want}")

    def _homography(self, get, col, label, o2c):
        Hs = np.stack([np.stack([get(f"H_{i}{j}").astype(np.float64) for j in range(3)],
                                axis=-1) for i in range(3)], axis=-2)
        err = np.abs(Hs[:, 2, 2] - 1.0)
        if not err.max() <= HOMOGRAPHY_NORM_TOL:
            i = int(np.argmax(~(err <= HOMOGRAPHY_NORM_TOL)))
            self.fail(f"{col('H_22')}: {label(i)}: expected 1 (H normalised so that H_22 = 1), "
                      f"found {_num(Hs[i, 2, 2])}")
        R_ref, t_ref = self.ref_obj2cam[:3, :3], self.ref_obj2cam[:3, 3]
        R = o2c[:, :3, :3] @ R_ref.T
        t = o2c[:, :3, 3] - (R @ t_ref[:, None])[..., 0]
        G = R + t[:, :, None] * self.ref_n[None, None, :] / self.ref_d
        K = self.ds.camera.K
        G = K @ G @ np.linalg.inv(K)
        with np.errstate(divide="ignore", invalid="ignore"):
            G = G / G[:, 2:3, 2:3]
            x = np.column_stack([self.h_points, np.ones(len(self.h_points))])
            a = np.einsum("nij,kj->nki", Hs, x)
            b = np.einsum("nij,kj->nki", G, x)
            a = a[..., :2] / a[..., 2:]
            b = b[..., :2] / b[..., 2:]
            d = np.hypot(*np.moveaxis(a - b, -1, 0))
        worst = np.where(np.isnan(d), np.inf, d).max(axis=1)
        self._note("homography_px", worst)
        if not worst.max() <= HOMOGRAPHY_TOL_PX:
            i = int(np.argmax(~(worst <= HOMOGRAPHY_TOL_PX)))
            k = int(np.argmax(np.where(np.isnan(d[i]), np.inf, d[i])))
            self.fail(f"{col('H_ij')}: {label(i)}: H = {Hs[i].tolist()} maps the reference-view "
                      f"contour point {_pixel(*self.h_points[k])} to {_pixel(*a[i, k])}, "
                      f"expected the plane homography of reference.cam2world and obj2cam "
                      f"(desired -> current, px), which maps it to {_pixel(*b[i, k])}: "
                      f"{worst[i]:.3g} px apart (tolerance {HOMOGRAPHY_TOL_PX:g} px)")

    # ------------------------------------------------------------------ 7. contours

    def contours(self):
        N = self.N
        if N == 0:
            return
        ref_file = self.root / "contours/reference_uv.npy"
        n_in = 0
        for j in range(0, N, CHUNK_SAMPLES):
            S = np.asarray(self.samples[j:j + CHUNK_SAMPLES])
            U = np.asarray(self.ref_uv[j:j + CHUNK_SAMPLES])
            self._samples(ref_file, "the reference view", j, S, U, self.ref_obj2cam,
                          "reference.cam2world")
            n_in += int(np.count_nonzero(self.in_image(U)))
        ref = self.m["reference"]["truth"]
        err = abs(ref["inview_fraction"] - n_in / N)
        self._note("fraction", err)
        if not err <= FRACTION_TOL:
            self.fail(f"{self.mpath}: field 'reference.truth.inview_fraction': "
                      f"{_num(ref['inview_fraction'])}, expected the share of the samples of "
                      f"{ref_file.name} inside the image, {n_in}/{N} = {_num(n_in / N)}")
        uv_file = self.root / "contours/uv.npy"
        fl_file = self.root / "contours/flags.npy"
        fractions = {c: self.table[c].to_numpy(dtype=np.float64)
                     for c in ("occluded_fraction", "inview_fraction", "visible_fraction")}
        per = max(1, WINDOW_BYTES // (N * 2 * 8))
        for i, uv, flags in _frames(self.uv, self.flags, per):
            counts = np.zeros(3, np.int64)
            for j in range(0, N, CHUNK_SAMPLES):
                S = np.asarray(self.samples[j:j + CHUNK_SAMPLES])
                U = np.asarray(uv[j:j + CHUNK_SAMPLES])
                F = np.asarray(flags[j:j + CHUNK_SAMPLES])
                self._samples(uv_file, f"frame {i}", j, S, U, self.table_obj2cam[i],
                              "obj2cam (truth.parquet)")
                counts += self._flags(fl_file, i, j, U, F)
            for (c, x), n, what in zip(fractions.items(), counts,
                                       ("flagged occluded (bit 1)", "not flagged outside the "
                                        "image (bit 2)", "with no flag"), strict=True):
                err = abs(x[i] - n / N)
                self._note("fraction", err)
                if not err <= FRACTION_TOL:
                    self.fail(f"{self.tpath}: column '{c}': frame {i}: {_num(x[i])}, expected the "
                              f"share of contour samples {what} in {fl_file.name}, "
                              f"{n}/{N} = {_num(n / N)}")

    def _samples(self, where, label, j, S, U, T, pose):
        bad = ~np.isfinite(U).all(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            self.fail(f"{where}: {label}: sample {j + k}: expected finite (u, v) px, found "
                      f"{U[k].tolist()}")
        P, z = self.project(S, T)
        behind = ~(z > 1e-3)
        if behind.any():
            k = int(np.argmax(behind))
            self.fail(f"{where}: {label}: sample {j + k}: contours/samples_obj.npy[{j + k}] is "
                      f"at depth {z[k]:.6g} m through {pose}; expected in front of the camera "
                      f"(> 0.001 m)")
        with np.errstate(over="ignore", invalid="ignore"):
            d = np.hypot(U[:, 0] - P[:, 0], U[:, 1] - P[:, 1])
        self._note("projection_px", d)
        if not d.max() <= PROJECTION_TOL_PX:
            k = int(np.argmax(~(d <= PROJECTION_TOL_PX)))
            self.fail(f"{where}: {label}: sample {j + k}: {_pixel(*U[k])}, expected the "
                      f"projection of contours/samples_obj.npy[{j + k}] through {pose} and "
                      f"camera.K, {_pixel(*P[k])}: {d[k]:.3g} px apart (tolerance "
                      f"{PROJECTION_TOL_PX:g} px)")

    def _flags(self, where, i, j, U, F):
        unknown = (F & ~np.uint8(FLAG_BITS)) != 0
        if unknown.any():
            k = int(np.argmax(unknown))
            self.fail(f"{where}: frame {i}: sample {j + k}: flags {int(F[k])}, expected a "
                      f"combination of bits {OCCLUDED} (occluded) and {OUTSIDE} (outside the "
                      f"image)")
        inside = self.in_image(U)
        flagged_out = (F & OUTSIDE) != 0
        wrong = flagged_out == inside
        if wrong.any():
            k = int(np.argmax(wrong))
            state = "set" if flagged_out[k] else "clear"
            where_uv = "inside" if inside[k] else "outside"
            self.fail(f"{where}: frame {i}: sample {j + k}: flags {int(F[k])}: bit {OUTSIDE} "
                      f"(outside the image) is {state}, but contours/uv.npy puts the sample "
                      f"at {_pixel(*U[k])}, {where_uv} the {self.W}x{self.H} image")
        return (np.count_nonzero(F & OCCLUDED), np.count_nonzero(inside),
                np.count_nonzero(F == 0))
