import numpy as np

from vsreplay.synth import raycast, shapes


def _square(z, half=0.1):
    V = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return V, np.array([[0, 1, 2], [0, 2, 3]])


def test_segments_through_a_square_hand_cases():
    V, F = _square(0.5)
    occ = raycast.Occluders([(V, F)])
    eye = np.zeros(3)
    pts = np.array([
        [0.0, 0.0, 1.0],      # behind the square, straight through: hidden
        [0.15, 0.0, 1.0],     # the segment crosses z = 0.5 at x = 0.075: hidden
        [0.25, 0.0, 1.0],     # crosses at x = 0.125: misses
        [0.0, 0.0, 0.4],      # in front of the square: visible
        [0.0, 0.0, 0.5],      # on the square itself: not hidden by it
        [0.1999, 0.1999, 1.0],  # crosses at (0.09995, 0.09995): inside, near the corner
    ])
    assert occ.occluded(eye, pts).tolist() == [True, True, False, False, False, True]


def test_against_an_analytic_disc_occluder():
    # an occluding disc of radius r at depth z0 hides exactly the points whose segment
    # passes within r of the axis at z0
    V, F = shapes.disc_mesh(0.05, sections=256)
    V = V + np.array([0.0, 0.0, 0.3])
    occ = raycast.Occluders([(V, F)])
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.3, 0.3, (2000, 2)), np.full(2000, 0.6)])
    radial = np.linalg.norm(pts[:, :2] * 0.3 / 0.6, axis=1)
    expect = radial < 0.05
    got = occ.occluded(np.zeros(3), pts)
    polygon = (radial < 0.05 * np.cos(np.pi / 256)) | (radial > 0.05)  # away from the facets
    np.testing.assert_array_equal(got[polygon], expect[polygon])
    assert expect.sum() > 100


def test_bounding_sphere_culling_changes_nothing():
    rng = np.random.default_rng(1)
    meshes = []
    for _ in range(5):
        V, F, _ = shapes.box_mesh(rng.uniform(0.01, 0.05, 3))
        meshes.append((V + rng.uniform(-0.1, 0.1, 3) + [0, 0, 0.3], F))
    pts = np.column_stack([rng.uniform(-0.2, 0.2, (500, 2)), np.full(500, 0.6)])
    fast = raycast.Occluders(meshes).occluded(np.zeros(3), pts)
    tris = np.concatenate([V[F] for V, F in meshes])
    brute = raycast.segment_hits_triangles(np.zeros(3), pts, tris, chunk=10)
    np.testing.assert_array_equal(fast, brute)
    assert 0 < fast.sum() < len(pts)
