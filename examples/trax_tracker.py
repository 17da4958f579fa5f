"""An example TraX tracker, in Python with ``trax.server`` (the protocol is the same from any
language: C, C++, Matlab through libtrax). It follows the target's patch by normalised
cross-correlation, like the plug-in example, and answers with the polygon it was given,
moved.

vsreplay starts it once per sequence (``trackers.toml`` beside this file names it), sends
the first frame with the target's contour as a polygon, then every frame as an image file.
Coordinates are pixels with the centre of the top-left pixel at (0, 0) (VOT's polygons and
vsreplay's agree). Run it by hand to see what it needs: nothing but ``vot-trax``, numpy and
OpenCV.
"""

import sys

import cv2
import numpy as np
import trax
import trax.server


def read(request_image):
    image = request_image["color"]
    return cv2.imread(image.path(), cv2.IMREAD_GRAYSCALE)


def polygon(points):
    return trax.Polygon.create([(float(u), float(v)) for u, v in points])


def main(search_px=24):
    server = trax.server.Server([trax.Region.POLYGON], [trax.Image.PATH],
                                tracker_name="ncc-trax", tracker_family="example")
    with server:
        while True:
            request = server.wait()
            if request.type == trax.TraxStatus.QUIT:
                return 0
            gray = read(request.image).astype(np.float32)
            if request.type == trax.TraxStatus.INITIALIZE:
                region = request.objects[0][0]
                points = np.array([region.get(i) for i in range(region.size())])
                (x0, y0), (x1, y1) = np.floor(points.min(0)).astype(int), \
                    np.ceil(points.max(0)).astype(int)
                patch, shift = gray[y0:y1 + 1, x0:x1 + 1].copy(), np.zeros(2)
                server.status([(region, {})])
                continue
            dx, dy = np.round(shift).astype(int)
            wx0, wy0 = max(x0 + dx - search_px, 0), max(y0 + dy - search_px, 0)
            window = gray[wy0:y1 + dy + search_px + 1, wx0:x1 + dx + search_px + 1]
            _, best, _, (u, v) = cv2.minMaxLoc(cv2.matchTemplate(window, patch,
                                                                 cv2.TM_CCOEFF_NORMED))
            shift = np.array([wx0 + u - x0, wy0 + v - y0], dtype=np.float64)
            status = "tracking" if best >= 0.6 else "lost"
            server.status([(polygon(points + shift), {"status": status})])


if __name__ == "__main__":
    sys.exit(main())
