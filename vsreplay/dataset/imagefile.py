"""Image files (PNG, PNM): their headers read and checked before any image is decoded."""

import os
import struct
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vsreplay.dataset.format import (
    CHANNELS,
    MAX_IMAGE_SIDE,
    PNG_COLOR_TYPES,
    PNG_MAX_EXPANSION,
    PNG_SLACK_BYTES,
)
from vsreplay.errors import DatasetError
from vsreplay.limits import READ_MAX_PIXELS

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_COLOR_NAMES = {0: "gray", 2: "RGB", 3: "palette", 4: "gray + alpha", 6: "RGBA"}
_PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}
_HEADER_BYTES = 1024


@dataclass(frozen=True)
class ImageHeader:
    """What an image file's header declares.

    Attributes
    ----------
    kind : {"PNG", "PNM"}
    width, height : int
        px.
    bit_depth : int
        Bits per sample.
    color_type : int or None
        The PNG colour type (0 gray, 2 RGB, 3 palette, 4 gray + alpha, 6 RGBA).
    channels : int
    """

    kind: str
    width: int
    height: int
    bit_depth: int
    color_type: int | None
    channels: int

    def describe(self):
        kind = self.kind if self.color_type is None else \
            f"{self.kind} colour type {self.color_type} " \
            f"({_PNG_COLOR_NAMES.get(self.color_type, 'invalid')})"
        return f"a {self.width}x{self.height} {self.bit_depth}-bit {kind}"


def _png_header(head):
    if len(head) < 33 or head[12:16] != b"IHDR" or struct.unpack(">I", head[8:12])[0] != 13:
        return None
    width, height = struct.unpack(">II", head[16:24])
    depth, ctype = head[24], head[25]
    return ImageHeader("PNG", width, height, depth, ctype, _PNG_CHANNELS.get(ctype, 0))


def _pnm_header(head):
    magic = head[:2]
    need = 2 if magic in (b"P1", b"P4") else 3
    tokens, i = [], 2
    while len(tokens) < need and i < len(head):
        c = head[i:i + 1]
        if c == b"#":
            j = head.find(b"\n", i)
            i = len(head) if j < 0 else j + 1
        elif c.isspace():
            i += 1
        else:
            j = i
            while j < len(head) and head[j:j + 1].isdigit():
                j += 1
            if j == i:
                return None
            tokens.append(int(head[i:j]))
            i = j
    if len(tokens) < need:
        return None
    maxval = tokens[2] if need == 3 else 1
    depth = 1 if maxval == 1 and need == 2 else (8 if maxval < 256 else 16)
    channels = 3 if magic in (b"P3", b"P6") else 1
    return ImageHeader("PNM", tokens[0], tokens[1], depth, None, channels)


def read_image_header(path, where=None):
    """The header of a PNG or PNM (PGM, PPM) file, read without decoding the image.

    Raises
    ------
    DatasetError
        If the file cannot be read, is neither PNG nor PNM, or its header is broken.
    """
    where = where or str(path)
    try:
        with open(path, "rb") as f:
            head = f.read(_HEADER_BYTES)
    except OSError as e:
        raise DatasetError(f"{where}: cannot read image: {e.strerror or e}") from None
    return _parse_header(head, where)


def _parse_header(head, where):
    if head.startswith(PNG_SIGNATURE):
        header = _png_header(head)
        what = "PNG"
    elif head[:1] == b"P" and head[1:2] in b"123456" and len(head) > 2 and \
            head[2:3].isspace():
        header = _pnm_header(head)
        what = "PNM"
    else:
        kind = "a JPEG" if head[:3] == b"\xff\xd8\xff" else "no PNG or PNM signature"
        raise DatasetError(f"{where}: not a decodable image (expected a PNG or PNM file, "
                           f"found {kind})")
    if header is None:
        raise DatasetError(f"{where}: not a decodable image (a {what} file with a broken "
                           f"header)")
    return header


def check_image_header(header, expect, where):
    """Refuse an image whose header differs from what the dataset says, or that is larger
    than :data:`~vsreplay.dataset.format.MAX_IMAGE_SIDE`, before it is decoded.

    Parameters
    ----------
    header : ImageHeader
    expect : tuple (width, height, color) or None
        ``color`` is ``"rgb"`` or ``"gray"``: the file must then be an 8-bit PNG of
        exactly that size and PNG colour type. None: only the size limit.
    where : str
        The file (and frame), for messages.
    """
    if expect is None:
        if not (1 <= header.width <= MAX_IMAGE_SIDE and 1 <= header.height <= MAX_IMAGE_SIDE):
            raise DatasetError(f"{where}: expected an image of at most {MAX_IMAGE_SIDE} px a "
                               f"side, found {header.describe()} (not decoded)")
        if header.width * header.height > READ_MAX_PIXELS:
            raise DatasetError(f"{where}: expected an image of at most {READ_MAX_PIXELS} px "
                               f"(4096 x 4096), found {header.describe()}: "
                               f"{header.width * header.height} px (not decoded)")
        return
    w, h, color = expect
    ok = (header.kind, header.width, header.height, header.bit_depth, header.color_type) == \
        ("PNG", w, h, 8, PNG_COLOR_TYPES[color])
    if not ok:
        ctype = PNG_COLOR_TYPES[color]
        raise DatasetError(f"{where}: expected a {w}x{h} 8-bit PNG colour type {ctype} "
                           f"({_PNG_COLOR_NAMES[ctype]}), found {header.describe()} "
                           f"(refused from its header, not decoded)")


def max_png_bytes(width, height, channels):
    """Largest PNG file accepted for an image of this size (see ``PNG_MAX_EXPANSION``)."""
    return PNG_MAX_EXPANSION * height * (width * channels + 1) + PNG_SLACK_BYTES


def read_image(path, expect=None, where=None):
    """Read an image file as uint8 RGB (H, W, 3) or gray (H, W).

    The header is checked before the image is decoded (see
    :func:`check_image_header`): a file declaring an image larger than the dataset's,
    or than :data:`~vsreplay.dataset.format.MAX_IMAGE_SIDE`, is never decoded.

    Parameters
    ----------
    path : str or Path
        A PNG or PNM (PGM, PPM) file.
    expect : tuple (width, height, color) or None
        What a dataset's frame must be: an 8-bit PNG of this size, ``color`` ``"rgb"`` or
        ``"gray"``.
    where : str, optional
        The file (and frame) for messages; the path by default.
    """
    path = Path(path)
    where = where or str(path)
    try:
        with open(path, "rb") as f:
            head = f.read(_HEADER_BYTES)
            header = _parse_header(head, where)
            check_image_header(header, expect, where)
            size = os.fstat(f.fileno()).st_size
            limit = max_png_bytes(header.width, header.height, max(header.channels, 1))
            if header.kind == "PNG" and size > limit:
                raise DatasetError(f"{where}: {size} bytes, expected at most {limit} for "
                                   f"{header.describe()}")
            data = head + f.read()
    except OSError as e:
        raise DatasetError(f"{where}: cannot read image: {e.strerror or e}") from None
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DatasetError(f"{where}: not a decodable image (its {header.kind} data is "
                           f"damaged)")
    if img.dtype != np.uint8:
        raise DatasetError(f"{where}: expected an 8-bit image, found {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    if expect is not None:
        w, h, color = expect
        ch = 1 if img.ndim == 2 else img.shape[2]
        if img.shape[:2] != (h, w) or ch != CHANNELS[color]:
            raise DatasetError(f"{where}: expected {w}x{h} with {CHANNELS[color]} "
                               f"channel(s), decoded {img.shape[1]}x{img.shape[0]} with {ch}")
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
