"""Serve any vsreplay tracker over TraX, as its own process.

``python -m vsreplay.replay.trax_server TRACKER [--fps F]`` (TRACKER: any name of the
registry, ``package.module:Factory?key=value`` included) speaks TraX on the streams its
client gives it (``TRAX_IN``, ``TRAX_OUT``), so that a Python tracker can be run the way a
tracker in any other language is: isolated, killed when it hangs. Regions are converted from
and to the VOT toolkit's pixel convention; each answer carries properties ``time_ms`` (the
tracker's own step, ms) and ``status`` (``tracking`` or ``lost``).
"""

import argparse
import sys
import time

import numpy as np

from vsreplay.dataset.vot import from_vot_px, to_vot_px
from vsreplay.replay.api import LOST, TRACKING, TrackStep
from vsreplay.replay.trax_client import polygon_region, region_vertices


class Echo:
    """A tracker that reports its initial contour on every frame: it measures what the
    protocol itself costs (the round trip minus a step that does nothing)."""

    name = "echo"

    def init(self, image, contour_px):
        self.contour = np.array(contour_px, dtype=np.float64)

    def track(self, image):
        return TrackStep(self.contour, np.eye(3), TRACKING)


def initial_contour(trax, region, *properties):
    """The initial contour (N, 2) px: the ``vsreplay.contour`` property where the client
    sent one (full precision), else the region's vertices."""
    for props in properties:
        text = props.get("vsreplay.contour") if hasattr(props, "get") else None
        if text:
            return np.array([float(x) for x in text.split(",")]).reshape(-1, 2)
    pts = region_vertices(trax, region)
    if pts is None:
        raise ValueError("the initial region is neither a polygon nor a rectangle")
    return from_vot_px(pts)


def step_properties(step):
    """What a TrackStep says beside its contour, as TraX properties (text): the homography
    (9 numbers, full precision), the NIS and its degrees of freedom, iterations,
    constrained directions and why it is lost, where it has them."""
    out = {"iterations": str(int(step.iterations))}
    if step.homography is not None and np.all(np.isfinite(step.homography)):
        out["homography"] = ",".join(repr(float(h)) for h in np.ravel(step.homography))
    if step.nis is not None and step.dof:
        out["nis"], out["dof"] = repr(float(step.nis)), str(int(step.dof))
    if step.constrained is not None:
        out["constrained"] = str(int(step.constrained))
    if step.lost_reason:
        out["lost_reason"] = str(step.lost_reason)
    return out


def _image(trax, images):
    """The colour channel of a request as a uint8 RGB or gray array."""
    import cv2

    img = images["color"]
    kind = img.type() if callable(img.type) else img.type
    if kind == trax.Image.MEMORY:
        arr = img.array()
        return arr[:, :, 0] if arr.ndim == 3 and arr.shape[2] == 1 else arr
    if kind == trax.Image.PATH:
        arr = cv2.imread(img.path(), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise ValueError(f"cannot read the image {img.path()!r}")
        return arr if arr.ndim == 2 else cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
    raise ValueError(f"an image of type {kind!r}: expected a path or memory")


def serve(spec, fps=25.0):
    """Run the TraX server loop of tracker ``spec`` until the client quits."""
    import trax
    import trax.server

    from vsreplay.replay.registry import resolve

    entry = resolve(spec, check=False)
    server = trax.server.Server([trax.Region.POLYGON, trax.Region.RECTANGLE],
                                [trax.Image.PATH, trax.Image.MEMORY],
                                tracker_name=entry.spec, tracker_family="vsreplay")
    tracker = None
    with server:
        while True:
            request = server.wait()
            if request.type == trax.TraxStatus.QUIT:
                break
            image = _image(trax, request.image)
            if request.type == trax.TraxStatus.INITIALIZE:
                region, props = request.objects[0]
                tracker = entry.make(fps)
                tracker.init(image, initial_contour(trax, region, props, request.properties))
                server.status([(region, {})])
                continue
            t0 = time.perf_counter()
            step = tracker.track(image)
            ms = 1e3 * (time.perf_counter() - t0)
            props = {"time_ms": repr(ms), "status": step.status, **step_properties(step)}
            contour = step.contour_px
            if contour is None or not np.all(np.isfinite(contour)):
                server.status([(trax.Special.create(0), {**props, "status": LOST})])
                continue
            server.status([(polygon_region(trax, to_vot_px(contour)), props)])


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m vsreplay.replay.trax_server",
                                description="serve a vsreplay tracker over TraX")
    p.add_argument("tracker", help="a tracker name, package.module:Factory[?key=value] "
                   "(vsreplay.replay.trax_server:Echo: the protocol's own cost)")
    p.add_argument("--fps", type=float, default=25.0, help="frame rate given to the factory")
    args = p.parse_args(argv)
    serve(args.tracker, args.fps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
