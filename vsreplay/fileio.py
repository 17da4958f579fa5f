"""Reading input files: numeric text records and content hashes, in one place.

``numeric_lines`` reads files of numbers, one record a line (TUM trajectories,
corner files, initial contours) without ever echoing their content in a message;
``read_bounded`` reads a regular file of bounded size. Files are written by
:mod:`vsreplay.outputs`.
"""

import hashlib
import os
import stat
from pathlib import Path

from vsreplay import limits
from vsreplay.errors import InputError


def read_bounded(path, what, limit=limits.MAX_TEXT_FILE_BYTES, error=InputError):
    """The bytes of a regular file of at most ``limit`` bytes; ``error`` otherwise.

    A FIFO, a device (``/dev/zero``), a folder or a file over the limit is refused before
    anything is read; the message names the file and what was found, never its content.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise error(f"{path}: cannot read {what}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise error(f"{path}: cannot read {what}: expected a regular file, found {kind}")
        if st.st_size > limit:
            raise error(f"{path}: {what} of {st.st_size} bytes; the limit is {limit} bytes")
        with os.fdopen(os.dup(fd), "rb") as f:
            data = f.read(limit + 1)
    finally:
        os.close(fd)
    if len(data) > limit:
        raise error(f"{path}: {what} over the limit of {limit} bytes")
    return data


def nesting_depth(obj, limit=limits.MAX_NESTING):
    """Depth of nested dicts and lists in ``obj`` (iterative: no recursion limit), counting
    up to ``limit + 1`` at most."""
    depth, level = 0, [obj]
    while level and depth <= limit:
        nxt = []
        for x in level:
            if isinstance(x, dict):
                nxt.extend(x.values())
            elif isinstance(x, list | tuple):
                nxt.extend(x)
        if not nxt:
            break
        depth += 1
        level = nxt
    return depth


def numeric_lines(path, what, expected, columns_hint, allow_nan=False, limit=None):
    """The numeric records of a text file: ``[(line number, [floats]), ...]``.

    ``#`` starts a comment, commas count as spaces, blank lines are skipped.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is, for messages ("TUM trajectory").
    expected : int
        Numbers per line.
    columns_hint : str
        The expected layout, for messages ("t tx ty tz qx qy qz qw").
    allow_nan : bool
        Accept ``nan`` (a record without a value) besides finite numbers.
    limit : int, optional
        Largest file size, bytes (default :data:`vsreplay.limits.MAX_TEXT_FILE_BYTES`).

    Raises
    ------
    InputError
        Naming the file and line of the first bad record.
    """
    path = Path(path)
    try:
        lines = read_bounded(path, what, limit or limits.MAX_TEXT_FILE_BYTES).decode(
            "utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{path}: cannot read {what}: not UTF-8 text") from None
    rows = []
    for i, line in enumerate(lines, start=1):
        body = line.split("#", 1)[0].replace(",", " ").strip()
        if not body:
            continue
        fields = body.split()
        try:
            vals = [float(p) for p in fields]
        except ValueError:
            bad = next(k for k, p in enumerate(fields, 1) if not _is_float(p))
            raise InputError(f"{path}:{i}: expected {expected} numbers '{columns_hint}', "
                             f"found {len(fields)} fields, field {bad} not a number") from None
        bad = [v for v in vals if v in (float("inf"), float("-inf")) or (v != v
                                                                          and not allow_nan)]
        if len(vals) != expected or bad:
            what_found = f"{len(bad)} not finite" if bad else f"{len(vals)}"
            raise InputError(f"{path}:{i}: expected {expected} finite numbers "
                             f"'{columns_hint}', found {what_found}")
        rows.append((i, vals))
    return rows


def _is_float(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def sha256_file(path, chunk=1 << 20):
    """Hex sha256 of a regular file's bytes, read in chunks (memory flat in the file's
    size); InputError for a FIFO, a device or a folder (they never end, or block)."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise InputError(f"{path}: expected a regular file to hash")
        h = hashlib.sha256()
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def sha256_bytes(data):
    """Hex sha256 of ``data`` (bytes)."""
    return hashlib.sha256(data).hexdigest()


def read_document(path, what, kind="json", error=InputError):
    """A JSON or TOML file as a dict: a regular file of at most
    :data:`~vsreplay.limits.MAX_DOCUMENT_BYTES`, UTF-8, valid, nested at most
    :data:`~vsreplay.limits.MAX_NESTING` levels, an object at the top; ``error``
    otherwise, naming the file."""
    import json
    import tomllib

    data = read_bounded(path, what, limits.MAX_DOCUMENT_BYTES, error)
    try:
        text = data.decode("utf-8")
        doc = json.loads(text) if kind == "json" else tomllib.loads(text)
    except UnicodeDecodeError as e:
        raise error(f"{path}: expected UTF-8 text, found undecodable bytes at byte "
                    f"{e.start}") from None
    except (ValueError, tomllib.TOMLDecodeError) as e:
        raise error(f"{path}: not valid {kind.upper()}: {e}") from None
    except RecursionError:
        raise error(f"{path}: not valid {kind.upper()}: nested deeper than Python can "
                    f"parse") from None
    if not isinstance(doc, dict):
        raise error(f"{path}: expected a {kind.upper()} object at the top, found "
                    f"{type(doc).__name__}")
    if nesting_depth(doc) > limits.MAX_NESTING:
        raise error(f"{path}: nested deeper than {limits.MAX_NESTING} levels")
    return doc


def folder_document(folder, name, beside):
    """The JSON document ``folder/name`` when ``folder`` is a real folder holding it and
    the file ``beside`` (how run folders are recognised), else None."""
    folder = Path(folder)
    doc = folder / name
    if folder.is_symlink() or not doc.is_file() or not (folder / beside).is_file():
        return None
    try:
        return read_document(doc, name)
    except InputError:
        return None


#: How each kind of folder vsreplay writes is recognised: (document, the file beside it,
#: the document's field and the value it must hold; None: present).
FOLDER_KINDS = {
    "dataset": ("manifest.json", "truth.parquet", "format", "vsreplay-dataset"),
    "replay run": ("run.json", "frames.parquet", "metric_spec_version", None),
    "servo run": ("run.json", "steps.parquet", "kind", "servo"),
    "sweep": ("sweep.json", "results.parquet", "kind", "sweep"),
}


def folder_kind(path):
    """Which kind of vsreplay folder ``path`` is (a key of :data:`FOLDER_KINDS`), or None
    (not a real folder, not one of them, or not finished: its document is written last)."""
    docs = {}  # each document read once (a replay and a servo run share run.json)
    for kind, (name, beside, key, value) in FOLDER_KINDS.items():
        if not (Path(path) / beside).is_file():
            continue
        if name not in docs:
            docs[name] = folder_document(path, name, beside)
        doc = docs[name]
        if isinstance(doc, dict) and key in doc and (value is None or doc[key] == value):
            return kind
    return None


def read_parquet(path, what):
    """A Parquet table as a pandas DataFrame: a regular file (not a FIFO or a device), of at
    most :data:`~vsreplay.limits.MAX_PARQUET_BYTES`, that pyarrow can read; InputError
    naming the file and what was found otherwise (pyarrow raises many types for a damaged
    or foreign file)."""
    import pandas as pd

    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as e:
        raise InputError(f"{path}: cannot read {what}: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{path}: cannot read {what}: expected a regular file")
    if st.st_size > limits.MAX_PARQUET_BYTES:
        raise InputError(f"{path}: {what} of {st.st_size} bytes; the limit is "
                         f"{limits.MAX_PARQUET_BYTES} bytes")
    try:
        return pd.read_parquet(path)
    except Exception as e:  # ArrowInvalid, OSError, ValueError, ...
        first = (str(e).splitlines() or [type(e).__name__])[0][:200]
        raise InputError(f"{path}: cannot read {what} (not a Parquet table?): {first}") from None
