"""The dataset format (version 1): write, read (streaming) and validate.

Imported by ``synth`` (the writer), ``replay`` (the reader) and ``reports``; it imports
only ``geometry`` and the file helpers.

Layout of a dataset folder::

    manifest.json           written last; format, generator, resolved spec, seed, camera,
                            fps, frame count, reference view, sha256 and size of every file
    reference.png           the desired (reference) view, without occluders
    frames/000000.png       8-bit frames (stereo: frames/left/ and frames/right/)
    truth.parquet           one row per frame (see ``manifest["truth"]["units"]``)
    contours/samples_obj.npy  (N, 3) float64, m: contour samples in the object frame
    contours/uv.npy         (T, N, 2) float64, px: the samples projected in each frame
    contours/flags.npy      (T, N) uint8: bit 1 occluded, bit 2 outside the image
    contours/reference_uv.npy  (N, 2) float64, px: the samples in the reference view
    masks/000000.png        optional, uint8: 255 where the target is visible, else 0

A dataset is written into a hidden sibling folder (``.NAME.partial-PID``) and
renamed when whole, so a folder with a manifest is complete (see
:mod:`vsreplay.outputs` for the rules every writer follows).
"""

from vsreplay.dataset.format import FORMAT, FORMAT_VERSION, OCCLUDED, OUTSIDE, frame_name
from vsreplay.dataset.images import ImageFolder, read_corner_file
from vsreplay.dataset.reader import Dataset, Frame, dataset_summary, open_dataset, read_image
from vsreplay.dataset.validate import validate_dataset
from vsreplay.dataset.writer import (
    DatasetWriter,
    check_dataset_destination,
    encode_png,
    is_dataset,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "OCCLUDED",
    "OUTSIDE",
    "Dataset",
    "DatasetWriter",
    "Frame",
    "ImageFolder",
    "check_dataset_destination",
    "dataset_summary",
    "encode_png",
    "frame_name",
    "is_dataset",
    "open_dataset",
    "read_corner_file",
    "read_image",
    "validate_dataset",
]
