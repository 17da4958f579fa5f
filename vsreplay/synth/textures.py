"""Procedural textures for synthetic scenes: book covers, leaves, tables, clutter.

Nothing is downloaded: every texture is drawn with numpy and OpenCV from an
explicit :class:`numpy.random.Generator`, so the same generator state gives a
byte-identical array (no global RNG, no clock). Every function returns a
C-contiguous ``(H, W, 3)`` ``uint8`` array of sRGB values (channel order R, G,
B; 0-255). Image coordinates are (column ``x``, row ``y``) with row 0 at the
top.

Bad arguments raise :class:`ValueError` whose message names the argument, what
was expected and what was got. Sizes must be integers in
[:data:`MIN_SIZE_PX`, :data:`MAX_SIZE_PX`] (book covers: at least
:data:`MIN_COVER_SIZE_PX`).

Feature sizes (ring spacing, stripe width, text height, ...) are fractions of
the texture size, so a texture keeps its look at any resolution.

The generators are in :mod:`~vsreplay.synth.texture_cover`,
:mod:`~vsreplay.synth.texture_leaf`, :mod:`~vsreplay.synth.texture_surface` and
:mod:`~vsreplay.synth.texture_pattern`, drawn with the primitives of
:mod:`~vsreplay.synth.texture_base`; this module is their public face.
"""

from vsreplay.synth.texture_base import MAX_SIZE_PX, MIN_SIZE_PX, WORDS
from vsreplay.synth.texture_cover import (
    _BOOK_BACKGROUNDS,  # noqa: F401 (read by tests/test_textures.py)
    COVER_BORDER_FRACTION,
    MIN_COVER_SIZE_PX,
    book_cover,
    cover_border_px,
)
from vsreplay.synth.texture_leaf import leaf_texture
from vsreplay.synth.texture_pattern import PATTERN_KINDS, pattern_texture
from vsreplay.synth.texture_surface import SURFACE_KINDS, surface_texture

__all__ = [
    "COVER_BORDER_FRACTION",
    "MAX_SIZE_PX",
    "MIN_COVER_SIZE_PX",
    "MIN_SIZE_PX",
    "PATTERN_KINDS",
    "SURFACE_KINDS",
    "WORDS",
    "book_cover",
    "cover_border_px",
    "leaf_texture",
    "pattern_texture",
    "surface_texture",
]
