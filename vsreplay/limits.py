"""Limits on what vsreplay accepts, stated once and checked before any allocation.

Every reader and spec validator refers to these names; docs/outputs.md, "Limits", lists
them. What the tool generates is bounded more tightly (``MAX_*``) than what it reads
(``READ_MAX_*``: datasets and recordings made elsewhere).
"""

#: Frames of one dataset or sequence.
MAX_FRAMES = 100_000
#: Side of an image, px (Mesa's llvmpipe renders 4096 x 4096; 8192 fails in GL).
MAX_IMAGE_SIDE = 4096
#: Contour samples of a planar target.
MAX_CONTOUR_SAMPLES = 20_000
#: frames x contour samples: the truth contours take 17 bytes per sample and frame.
MAX_CONTOUR_VALUES = 50_000_000
#: Vertices of a polygon target or control points of a B-spline target.
MAX_VERTICES = 2_000
#: Largest magnitude of any number in a spec (m, deg, Hz, ...): beyond it nothing is physical.
MAX_ABS_VALUE = 1e6
#: Size of a text input file (TUM trajectory, corner file, initial contour, results), bytes.
MAX_TEXT_FILE_BYTES = 256 << 20
#: Size of a JSON or TOML file (manifest, run.json, spec, gate config), bytes.
MAX_DOCUMENT_BYTES = 64 << 20
#: Size of a URDF robot file, bytes, and its links (or joints): a robot arm has a handful.
MAX_URDF_BYTES = 4 << 20
MAX_URDF_LINKS = 64
#: Size of a Parquet table read back (frames.parquet, steps.parquet, results), bytes.
MAX_PARQUET_BYTES = 1 << 30
#: Nesting depth of a JSON or TOML document.
MAX_NESTING = 64

# --------------------------------------------------------------------------- reading
#: Most frames of a dataset or image folder read.
READ_MAX_FRAMES = 10**6
#: Longest image side read, px (frames, masks, the reference view, recordings).
READ_MAX_IMAGE_SIDE = 16384
#: Most pixels of one frame read (4096 x 4096, or any other shape of as many), refused from
#: its header before decoding: what scoring such frames takes is measured by
#: bench/bench_read_limit.py (docs/benchmarks/read-limit.md).
READ_MAX_PIXELS = 4096 * 4096
#: Most contour samples of a dataset's target.
READ_MAX_CONTOUR_SAMPLES = 10**5
#: Most points of a point target.
MAX_POINTS = 1024
#: Largest ``manifest.json``, bytes (a 10^6-frame stereo dataset with masks lists
#: 3 * 10^6 files at about 110 bytes each).
MAX_MANIFEST_BYTES = 512 << 20
#: Largest PNG file for its declared size: this many times its raw size (rows of
#: ``width * channels`` bytes, each with its filter byte) plus PNG_SLACK_BYTES.
#: zlib never expands data by more than 0.1 %; the factor is for ancillary chunks.
PNG_MAX_EXPANSION = 2
PNG_SLACK_BYTES = 1 << 20
