"""Ground truth against pixels: contours on silhouette edges, homographies, occlusion."""

import cv2
import numpy as np
import pytest
from helpers import make_dataset
from scipy.ndimage import map_coordinates

from vsreplay.dataset import OCCLUDED, OUTSIDE, open_dataset
from vsreplay.geometry import homography
from vsreplay.synth import render
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.scene import Scene, SceneObject, Surface
from vsreplay.synth.session import RenderSession

pytestmark = pytest.mark.render


def _edge_offsets(gray, uv, keep):
    """Signed offset (px) of the rendered edge from each contour sample, along its normal.

    For an anti-aliased silhouette of level 1 inside and 0 outside, the integral of the
    profile over [-a, a] along the outward normal is a + e for an edge at offset e.
    """
    tangent = np.roll(uv, -1, axis=0) - np.roll(uv, 1, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    a, ds = 4.0, 0.05
    s = np.arange(-a, a + ds / 2, ds)
    pts = uv[:, None, :] + s[None, :, None] * normal[:, None, :]
    img = gray.astype(np.float64) / 255.0
    prof = map_coordinates(img, [pts[..., 1].ravel(), pts[..., 0].ravel()], order=1)
    prof = prof.reshape(len(uv), len(s))
    if np.median(prof[:, 0]) < np.median(prof[:, -1]):  # normal pointed inwards
        prof = prof[:, ::-1]
    e = prof.sum(axis=1) * ds - a
    return e[keep]


def _straight(uv, max_turn_deg):
    t1 = uv - np.roll(uv, 2, axis=0)
    t2 = np.roll(uv, -2, axis=0) - uv
    cos = np.sum(t1 * t2, axis=1) / (np.linalg.norm(t1, axis=1) * np.linalg.norm(t2, axis=1))
    return np.degrees(np.arccos(np.clip(cos, -1, 1))) < max_turn_deg


@pytest.mark.parametrize("name", ["book-clean", "leaf-clutter-shadows", "perspective-strong"])
def test_true_contour_lies_on_the_rendered_silhouette_edge(name):
    spec, _ = load_scenario(name, ["frames=5"])
    seq = RenderSession(spec)
    target = seq.scene.get("target")
    white = SceneObject("target", "target", target.vertices, target.faces, None, Surface())
    cam = seq.camera
    assert (cam.width, cam.height) == (640, 480)
    offsets = []
    with render.Renderer(Scene((white,), ()), cam) as r:
        for k in range(seq.frames):
            plan = seq.plan(k, seq.trajectory_pose(k))
            img = r.render(plan.cam2world, flat=True, depth=False).color[..., 0]
            uv = plan.truth.contour_uv
            m = 6.0
            inside = (uv[:, 0] > m) & (uv[:, 0] < cam.width - m) & (uv[:, 1] > m) & \
                (uv[:, 1] < cam.height - m)
            keep = inside & _straight(uv, 8.0) & (plan.truth.contour_flags == 0)
            assert keep.mean() > 0.5
            offsets.append(_edge_offsets(img, uv, keep))
    e = np.concatenate(offsets)
    # measured: mean |e| 0.055 (book), 0.071 (leaf), 0.055 px (perspective), bias
    # 0.016-0.028 px, p95 0.13-0.17 px (MSAA 4x edge quantisation); a half-pixel
    # convention error would give a bias of 0.5 px
    assert np.mean(np.abs(e)) <= 0.25, np.mean(np.abs(e))
    assert abs(np.mean(e)) <= 0.05, np.mean(e)


def test_warping_the_reference_by_the_true_homography_gives_the_frame(tmp_path):
    ds = open_dataset(make_dataset(tmp_path, "book-clean",
                                   ["frames=4", "camera.noise_std=0.0"]))
    ref = cv2.cvtColor(ds.reference_image(), cv2.COLOR_RGB2GRAY).astype(np.float64)
    table = ds.truth()
    diffs, contrasts = [], []
    for frame in ds.frames():
        row = table.iloc[frame.index]
        G = np.array([[row[f"H_{i}{j}"] for j in range(3)] for i in range(3)])
        warped = cv2.warpPerspective(ref, G, (ds.camera.width, ds.camera.height),
                                     flags=cv2.INTER_LINEAR)
        corners = np.array([[row[f"corner{i}_u"], row[f"corner{i}_v"]] for i in range(4)])
        mask = np.zeros(warped.shape, np.uint8)
        cv2.fillPoly(mask, [np.round(corners * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
        mask = cv2.erode(mask, np.ones((7, 7), np.uint8)).astype(bool)
        cur = cv2.cvtColor(frame.image, cv2.COLOR_RGB2GRAY).astype(np.float64)
        diffs.append(np.mean(np.abs(warped - cur)[mask]))
        contrasts.append(np.std(cur[mask]))
        # and the corners are the reference corners mapped by G
        ref_corners = np.array([[ds.manifest["reference"]["truth"][f"corner{i}_{c}"]
                                 for c in "uv"] for i in range(4)])
        np.testing.assert_allclose(homography.apply_homography(G, ref_corners), corners, atol=1e-8)
    # measured: 2.4-2.7 gray levels of mean |difference| (bilinear resampling of the
    # printed cover) against a target contrast (std of gray) of 44-45, i.e. about 6 %;
    # 0.0 at the last frame, the desired view itself
    assert max(diffs) < 0.08 * min(contrasts), (diffs, contrasts)
    assert min(contrasts) > 30.0


def test_occlusion_flags_agree_with_the_rendered_visibility():
    # Ray casting against the scene's triangles (truth) and rasterisation (pixels) must
    # agree on what hides the target. Each contour sample is compared 2 px inside the
    # target, where the renderer's ids show the target or what hides it; samples whose
    # geometric visibility changes over those 2 px (an occluder edge) are left out.
    spec, _ = load_scenario("occlusion-sweep", ["frames=11"])
    seq = RenderSession(spec)
    target_id = [o.name for o in seq.scene.objects].index("target") + 1
    agree, total, fractions = 0, 0, []
    with render.Renderer(seq.scene, seq.camera) as r:
        for k in (3, 5, 7):
            plan = seq.plan(k, seq.trajectory_pose(k))
            ids = r.render_ids(plan.cam2world, plan.occluder_poses)
            uv, flags = plan.truth.contour_uv, plan.truth.contour_flags
            centre = uv.mean(axis=0)
            inward = uv + 2.0 * (centre - uv) / np.linalg.norm(centre - uv, axis=1,
                                                                 keepdims=True)
            px = np.round(inward).astype(int)
            seen = ids[px[:, 1], px[:, 0]] == target_id
            hidden_in = _hidden_on_target_plane(seq, plan, px.astype(float))
            hidden = (flags & OCCLUDED) > 0
            ok = (hidden_in == hidden) & ((flags & OUTSIDE) == 0)
            agree += int(np.sum(seen[ok] == ~hidden_in[ok]))
            total += int(ok.sum())
            fractions.append(plan.truth.row["occluded_fraction"])
    assert total > 2500
    assert agree / total > 0.998, agree / total
    # the coverage keyframes ask for 0.6 at s = 0.5 (frame 5 of 11), 0.3 at s = 0.3
    assert fractions[1] == pytest.approx(0.6, abs=2.0 / 1024)
    assert fractions[0] == pytest.approx(0.3, abs=2.0 / 1024)


def _hidden_on_target_plane(seq, plan, uv):
    """Geometric visibility of the target-plane points seen at pixels ``uv``."""
    from vsreplay.synth.truth import scene_occluders

    cam2world = plan.cam2world
    rays = np.column_stack([seq.camera.pixel_to_normalized(uv), np.ones(len(uv))])
    rays_w = rays @ cam2world[:3, :3].T
    eye = cam2world[:3, 3]
    t = -eye[2] / rays_w[:, 2]  # intersect the plane z = 0 of the object frame
    pts = eye + t[:, None] * rays_w
    return scene_occluders(seq.scene, plan.occluder_poses).occluded(eye, pts)
