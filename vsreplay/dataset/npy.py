"""``.npy`` arrays: headers checked before they are mapped (never unpickled), pages released."""

import math
import os
import stat
from pathlib import Path

import numpy as np

from vsreplay.errors import DatasetError, InputError


def _dtype_name(dt):
    if dt.hasobject:
        return f"{dt.str} (Python objects: a pickle)"
    if dt.names is not None:
        return f"a structured dtype {dt.descr}"
    return f"{dt.name} ({dt.str})"


def _read_npy_header(path, what, error):
    """``(shape, fortran, dtype, data offset, file size)`` of a regular ``.npy`` file."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise error(f"{path}: cannot read {what}: {e.strerror or e}") from None
    with os.fdopen(fd, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise error(f"{path}: cannot read {what}: expected a regular file")
        try:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, fortran, dt = np.lib.format.read_array_header_1_0(f)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dt = np.lib.format.read_array_header_2_0(f)
            else:
                raise ValueError(f"unknown .npy format version {version}")
        except (ValueError, SyntaxError, TypeError) as e:  # a bad magic string or header
            raise error(f"{path}: not a .npy array file: {e}") from None
        except OSError as e:
            raise error(f"{path}: cannot read {what}: {e.strerror or e}") from None
        return tuple(shape), fortran, dt, f.tell(), size


def _check_npy_size(path, shape, dt, offset, size, what, error):
    n_bytes = offset + math.prod(shape) * dt.itemsize
    if size != n_bytes:
        state = "truncated" if size < n_bytes else "longer than its header says"
        raise error(f"{path}: {state}: {size} bytes, expected {n_bytes} for {what}")


def npy_header(path, what="array", error=InputError):
    """The ``(shape, dtype)`` of a ``.npy`` file read elsewhere, from its header, after
    checking that it is one, holds numbers (no Python objects, no structure), is in C
    order and is exactly as long as its header says: a header promising terabytes is
    refused before anything is allocated. ``error`` names the file and what was found."""
    path = Path(path)
    shape, fortran, dt, offset, size = _read_npy_header(path, what, error)
    if dt.hasobject or dt.names is not None:
        raise error(f"{path}: {what}: expected a numeric array, found {_dtype_name(dt)}")
    if fortran and len(shape) > 1:
        raise error(f"{path}: {what}: expected C order, found Fortran order")
    _check_npy_size(path, shape, dt, offset, size, f"{what} {shape} {dt.name}", error)
    return shape, dt


def open_npy(path, dtype, shape):
    """Memory-map a ``.npy`` file after checking its header, never unpickling it.

    Parameters
    ----------
    path : Path
    dtype : str
        The only dtype accepted (``"<f8"``, ``"|u1"``).
    shape : tuple of int
        The only shape accepted.

    Returns
    -------
    numpy.memmap (read-only)

    Raises
    ------
    DatasetError
        Naming the file and what was found: not a ``.npy`` file, a pickle (object
        dtype), a structured, bool, complex or other dtype, another shape, Fortran
        order, or a file size that does not match the header.
    """
    path = Path(path)
    want = np.dtype(dtype)
    found_shape, fortran, dt, offset, size = _read_npy_header(path, "array", DatasetError)
    what = f"{want.name} ({want.str}), shape {tuple(shape)}, C order"
    if dt != want or dt.hasobject or dt.names is not None:
        raise DatasetError(f"{path}: dtype: expected {what}, found {_dtype_name(dt)}")
    if found_shape != tuple(shape):
        raise DatasetError(f"{path}: shape: expected {what}, found {found_shape}")
    if fortran and len(shape) > 1:
        raise DatasetError(f"{path}: expected {what}, found Fortran order")
    _check_npy_size(path, shape, dt, offset, size, what, DatasetError)
    try:
        return np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as e:
        raise DatasetError(f"{path}: cannot read: {e}") from None


def release_pages(*arrays):
    """Drop the resident pages of memory-mapped arrays (written pages are flushed first):
    loops over long datasets call it every few dozen frames, so that their resident
    memory stays flat in the dataset's size. Other arrays are left alone."""
    import mmap

    for a in arrays:
        base = a
        while base is not None and not isinstance(getattr(base, "_mmap", None), mmap.mmap):
            base = getattr(base, "base", None)
        if base is None:
            continue
        if base._mmap is not None and not base._mmap.closed:
            if getattr(base, "mode", "r") != "r":
                base.flush()
            base._mmap.madvise(mmap.MADV_DONTNEED)
