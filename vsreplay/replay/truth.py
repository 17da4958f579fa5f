"""What the run loop and the evaluation both need of a dataset and its truth."""

import numpy as np

from vsreplay.geometry.homography import normalize

RELEASE_EVERY = 32  # frames between drops of memory-mapped pages (peak: 32 frames of them)


def rotation_symmetric(dataset):
    """Whether the dataset's target looks the same turned about its centre (a disc: the
    manifest's ``target.symmetry`` is ``"rotation"``)."""
    manifest = getattr(dataset, "manifest", None) or {}
    return manifest.get("target", {}).get("symmetry") == "rotation"


def homography_to_truth(H_init2cur, G_ref2init, G_ref2cur):
    """Compare a tracker's homography with the truth in reference-view pixels.

    Returns the tracker's estimate of ``G_ref2cur`` (3, 3) = ``H_init2cur @ G_ref2init``.
    """
    return normalize(np.asarray(H_init2cur) @ np.asarray(G_ref2init))
