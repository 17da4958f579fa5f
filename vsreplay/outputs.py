"""The one rule for every path vsreplay writes.

1. It writes only inside the destination it was given, and never into its inputs:
   destinations and inputs are compared as resolved paths (:func:`check_destination`).
2. Names that become path components (``--name``, dataset folder names, tracker names)
   must be a single component (:func:`single_component`).
3. A destination is locked for the whole write (an exclusive ``flock`` on a hidden
   sibling ``.NAME.lock``); a second writer fails at once with a clear error
   (:class:`DestinationLock`).
4. It deletes only what it created: its own partial folder (``.NAME.partial-PID``,
   carrying a marker file), the partial folders of earlier runs that were killed (same
   marker, found while holding the lock, so no live writer owns them), and, where the
   user asked for a replacement (``--force``), the previous output of the same kind
   once the new one is complete. A folder appears whole or not at all: the partial
   folder is renamed into place without replacing anything that appeared meanwhile.
"""

import contextlib
import ctypes
import errno
import fcntl
import json
import os
import shutil
import signal
import sys
from pathlib import Path

import numpy as np

from vsreplay.errors import InputError

MARKER = ".vsreplay-partial"
"""File inside every partial folder: what vsreplay created and may delete."""


_INTERRUPTED = []


def _interrupt(signum, frame):
    _INTERRUPTED.append(signum)
    raise KeyboardInterrupt


def _excepthook(kind, value, tb, _default=sys.excepthook):
    if _INTERRUPTED and not issubclass(kind, KeyboardInterrupt):
        print(f"KeyboardInterrupt (signal {_INTERRUPTED[0]}; then {kind.__name__}: "
              f"{str(value)[:200]})", file=sys.stderr)
        return
    _default(kind, value, tb)


def interrupt_on_sigterm():
    """Make ``kill -TERM`` (and Ctrl-C) raise :class:`KeyboardInterrupt` in the main
    thread, so that a writer killed that way still removes its partial folder (rule 4)
    instead of leaving it for the next run to clear, and remember that it came: an error
    raised after it (a library interrupted half-way through an import or a C call) is its
    consequence, reported as the interruption (:func:`interrupted`). Every entry point
    that writes (the CLI, the benchmarks) calls it first."""
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    sys.excepthook = _excepthook


def interrupted():
    """Whether SIGINT or SIGTERM arrived in this process."""
    return bool(_INTERRUPTED)


def single_component(name, what):
    """``name`` if it is one plain path component; InputError otherwise.

    Refused: empty, ``.``/``..``, a separator or NUL, a leading dot (hidden names are
    the tool's partial folders and locks), names over 200 characters.
    """
    text = str(name)
    bad = (not text or text in (".", "..") or "/" in text or "\\" in text or "\0" in text
           or text.startswith(".") or len(text) > 200 or text != text.strip())
    if bad:
        raise InputError(f"{what} {text!r}: expected a plain name (one path component, no "
                         f"'/', not '.' or '..', no leading dot)")
    return text


def _resolved(path):
    return Path(os.path.abspath(Path(path).expanduser())).resolve(strict=False)


def _inside(a, b):
    """Whether resolved path ``a`` is ``b`` or lies below it."""
    return a == b or b in a.parents


def enclosing_output(path):
    """The vsreplay dataset, run or servo run folder that ``path`` lies in (itself
    excluded), or None."""
    for parent in _resolved(path).parents:
        if ((parent / "manifest.json").is_file() and (parent / "truth.parquet").is_file()) or \
                ((parent / "run.json").is_file() and ((parent / "frames.parquet").is_file()
                                                      or (parent / "steps.parquet").is_file())):
            return parent
    return None


def check_destination(dest, inputs=(), what="output"):
    """Check that ``dest`` may be written; returns it (as given, not resolved).

    Parameters
    ----------
    dest : str or Path
        The file or folder to create or replace.
    inputs : iterable of str or Path
        Everything the command reads: ``dest`` must not be one of them or lie inside one,
        and none of them may lie inside ``dest`` (replacing it would delete them).
    what : str
        What ``dest`` is, for messages (``"--out"``, ``"the report"``).

    Raises
    ------
    InputError
        When ``dest`` is a symbolic link, lies inside an input or inside another vsreplay
        dataset or run folder, contains an input, or lies under a file.
    """
    dest = Path(dest)
    if dest.is_symlink():
        raise InputError(f"{what} {dest}: is a symbolic link; give the folder it points to")
    real = _resolved(dest)
    for inp in inputs:
        if inp is None:
            continue
        r = _resolved(inp)
        if _inside(real, r):
            raise InputError(f"{what} {dest}: is inside the input {inp}; vsreplay never "
                             f"writes into its inputs, choose a destination outside it")
        if _inside(r, real):
            raise InputError(f"{what} {dest}: contains the input {inp}; writing it would "
                             f"replace that input, choose another destination")
    host = enclosing_output(real)
    if host is not None:
        raise InputError(f"{what} {dest}: is inside the vsreplay dataset or run folder "
                         f"{host}; choose a destination outside it")
    for parent in real.parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"{what} {dest}: {parent} is a file, not a folder")
    return dest


class DestinationLock:
    """An exclusive, non-blocking lock on a destination, held while it is written.

    The lock is ``flock`` on the hidden sibling ``.NAME.lock``, removed on release.
    A second writer (another process, or another lock in this one) gets an InputError.
    """

    def __init__(self, dest, what="output"):
        self.dest = Path(dest)
        self.path = self.dest.parent / f".{self.dest.name}.lock"
        self.what = what
        self._fd = None

    def acquire(self):
        try:
            self.dest.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"{self.what} {self.dest}: cannot create its folder: "
                             f"{e.strerror or e}") from None
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as e:
                raise InputError(f"{self.what} {self.dest}: cannot write there: "
                                 f"{e.strerror or e}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise InputError(f"{self.what} {self.dest}: is being written by another "
                                 f"vsreplay process (locked: {self.path}); wait for it or "
                                 f"choose another destination") from None
            try:  # the previous holder may have removed the file between open and flock
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                return self
            os.close(fd)

    def release(self):
        if self._fd is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False


def wait_unlocked(dest, timeout_s, poll_s=0.25):
    """Wait until no process holds ``dest``'s :class:`DestinationLock` (a writer of another
    run finishing its unit); False if one still does after ``timeout_s``."""
    import time

    deadline = time.monotonic() + timeout_s
    lock = DestinationLock(dest)
    while True:
        try:
            lock.acquire()
        except InputError:
            if time.monotonic() > deadline:
                return False
            time.sleep(poll_s)
            continue
        lock.release()
        return True


_libc = ctypes.CDLL(None, use_errno=True)
_renameat2 = getattr(_libc, "renameat2", None)
_AT_FDCWD, _RENAME_NOREPLACE = -100, 1


def rename_noreplace(src, dst):
    """Rename ``src`` to ``dst``, failing with FileExistsError if ``dst`` exists.

    Atomic (Linux ``renameat2`` with ``RENAME_NOREPLACE``) where the file system has it;
    elsewhere a check followed by a rename.
    """
    if _renameat2 is not None:
        rc = _renameat2(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst),
                        _RENAME_NOREPLACE)
        if rc == 0:
            return
        err = ctypes.get_errno()
        if err == errno.EEXIST:
            raise FileExistsError(err, os.strerror(err), str(dst))
        if err not in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
            raise OSError(err, os.strerror(err), str(dst))
    if os.path.lexists(dst):
        raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst))
    os.rename(src, dst)


def _partials(dest):
    prefix = f".{dest.name}.partial-"
    if not dest.parent.is_dir():
        return []
    return [p for p in dest.parent.iterdir()
            if p.name.startswith(prefix) and p.is_dir() and not p.is_symlink()
            and (p / MARKER).is_file()]


def replace_if(allowed, is_kind, kind):
    """The ``replace`` rule of :class:`AtomicDir` for an output of one kind: replace only
    when the user allowed it (``--force``) and only an output of that kind (``is_kind``);
    anything else at the destination is an InputError naming ``kind``."""
    def replaceable(path):
        if not allowed:
            return False
        if not is_kind(path):
            raise InputError(f"{kind} {path}: exists and is not a {kind}; refusing to "
                             f"replace it, even with --force")
        return True
    return replaceable


class AtomicDir:
    """Write a folder into a hidden partial sibling, then move it into place whole.

    Parameters
    ----------
    dest : str or Path
        The folder to create.
    inputs : iterable of paths
        What the command reads (see :func:`check_destination`).
    replace : callable or None
        ``replace(dest) -> bool``: whether an existing ``dest`` may be replaced (the
        user asked for it and it is an output of the same kind). None: an existing
        ``dest`` is an error. Checked on entry and again just before the swap.
    what : str
        What the folder is, for messages.
    exists_hint : str
        Said when ``dest`` exists and may not be replaced.

    Notes
    -----
    Use as a context manager; ``tmp`` is the folder to write into, :meth:`commit` moves
    it into place. Leaving the block without a commit (an exception, a signal turned
    into KeyboardInterrupt) deletes the partial folder. The destination stays locked
    from entry to exit.
    """

    def __init__(self, dest, *, inputs=(), replace=None, what="output", exists_hint=""):
        self.dest = Path(dest)
        self.inputs = list(inputs)
        self.replace = replace
        self.what = what
        self.exists_hint = exists_hint
        self.tmp = self.dest.parent / f".{self.dest.name}.partial-{os.getpid()}"
        self._lock = DestinationLock(self.dest, what)
        self._committed = False

    def _check_existing(self):
        if not os.path.lexists(self.dest):
            return
        if self.replace is None or not self.replace(self.dest):
            hint = f"; {self.exists_hint}" if self.exists_hint else ""
            raise InputError(f"{self.what} {self.dest}: already exists{hint}")

    def __enter__(self):
        check_destination(self.dest, self.inputs, self.what)
        self._check_existing()
        self._lock.acquire()
        try:
            for p in _partials(self.dest):  # killed runs' partial folders: ours to delete
                shutil.rmtree(p, ignore_errors=True)
            self.tmp.mkdir()
            (self.tmp / MARKER).write_text(f"vsreplay partial output of pid {os.getpid()}\n")
        except OSError as e:
            self._lock.release()
            raise InputError(f"{self.what} {self.dest}: cannot write there: "
                             f"{e.strerror or e}") from None
        except BaseException:
            self._lock.release()
            raise
        return self

    def commit(self):
        """Move the partial folder into place (replacing ``dest`` if allowed); returns
        ``dest``. Not after an interruption (:func:`interrupted`): what was interrupted
        half-way may have been swallowed by a library and left the output wrong."""
        if interrupted():
            raise KeyboardInterrupt
        self._check_existing()
        (self.tmp / MARKER).unlink()
        old = None
        if os.path.lexists(self.dest):
            old = self.dest.parent / f".{self.dest.name}.old-{os.getpid()}"
            os.rename(self.dest, old)
        try:
            rename_noreplace(self.tmp, self.dest)
        except FileExistsError:
            (self.tmp / MARKER).write_text("vsreplay partial output\n")
            raise InputError(f"{self.what} {self.dest}: appeared while vsreplay was writing "
                             f"it; left as it is, nothing written") from None
        except BaseException:
            if old is not None:
                os.rename(old, self.dest)
            raise
        self._committed = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.dest

    def __exit__(self, exc_type, exc, tb):
        try:
            if not self._committed:
                shutil.rmtree(self.tmp, ignore_errors=True)
        finally:
            self._lock.release()
        return False


@contextlib.contextmanager
def atomic_file(path, what="file"):
    """The one temp-file-and-rename write: yields the temporary path beside ``path`` for
    the caller to write; on leaving, renames it over ``path`` (an interruption or an error
    removes it instead, and ``path`` is as it was). An OSError of the rename is an
    InputError naming ``what`` and ``path``."""
    path = Path(path)
    tmp = path.parent / f".{path.name}.partial-{os.getpid()}"
    try:
        yield tmp
        if interrupted():
            raise KeyboardInterrupt
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise InputError(f"{what} {path}: cannot write: {e.strerror or e}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_file_atomic(path, data, *, inputs=(), what="file", locked=False):
    """Write ``data`` (bytes or str, UTF-8) to the file ``path`` whole or not at all.

    An existing regular file at ``path`` is replaced (that is what writing a report or a
    result file means); a folder or anything else at ``path`` is an error. ``path`` must
    not be an input nor lie inside one (:func:`check_destination`). ``locked``: the caller
    holds ``path``'s :class:`DestinationLock` (for the whole of a command that builds the
    file, so that a second one fails at once).
    """
    path = Path(path)
    check_destination(path, inputs, what)
    if os.path.lexists(path) and not path.is_file():
        raise InputError(f"{what} {path}: exists and is not a file; refusing to replace it")
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    with contextlib.nullcontext() if locked else DestinationLock(path, what), \
            atomic_file(path, what) as tmp:
        with open(tmp, "xb") as f:
            f.write(payload)
    return path


def _jsonable(x):
    """``x`` with NumPy scalars and arrays as Python values and non-finite floats as None
    (JSON has no NaN)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if x is None or isinstance(x, bool | int | float | str):
        return x
    return str(x)


def json_text(obj):
    """Strict JSON text of ``obj`` (see :func:`_jsonable`), indented, newline-terminated."""
    return json.dumps(_jsonable(obj), indent=1, allow_nan=False) + "\n"


# --------------------------------------------------------------------------- digests


def digest_path(folder):
    """The digest file of an output folder: its hidden sibling ``.NAME.digest.json``."""
    folder = Path(folder)
    return folder.parent / f".{folder.name}.digest.json"


def folder_digest(folder):
    """``{relative path: sha256}`` of every file below ``folder`` (a symbolic link is
    recorded as ``link -> target``, never followed)."""
    from vsreplay.fileio import sha256_file

    root = Path(folder)
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for name in sorted(filenames) + [d for d in dirnames if Path(dirpath, d).is_symlink()]:
            p = Path(dirpath, name)
            rel = p.relative_to(root).as_posix()
            out[rel] = f"link -> {os.readlink(p)}" if p.is_symlink() else sha256_file(p)
    return dict(sorted(out.items()))


def record_digest(folder, inputs=None):
    """Write the digest of ``folder`` (every file's sha256, and ``inputs``: what it was
    made from) beside it, last: a folder with a digest that matches is provably what its
    writer made."""
    doc = {"folder": Path(folder).name, "files": folder_digest(folder),
           "inputs": inputs or {}}
    write_file_atomic(digest_path(folder), json_text(doc), what="digest")


def digest_problem(folder, inputs=None):
    """Why ``folder`` is not what its digest says (None when it is): no digest, a file
    changed, added or missing, or other ``inputs``."""
    from vsreplay.fileio import read_document

    path = digest_path(folder)
    if not path.is_file():
        return "no digest (not finished, or not written by this version)"
    try:
        doc = read_document(path, "digest")
    except InputError as e:
        return f"its digest cannot be read ({e})"
    want, now = doc.get("files"), folder_digest(folder)
    if want != now:
        want = want if isinstance(want, dict) else {}
        for rel in sorted(set(want) | set(now)):
            if want.get(rel) != now.get(rel):
                what = "added" if rel not in want else "missing" if rel not in now else \
                    "changed"
                return f"{rel} {what} since it was written"
    if (doc.get("inputs") or {}) != (inputs or {}):
        return "made from other inputs"
    return None


def remove_own(folder):
    """Delete an output folder that its digest file proves vsreplay wrote (its contents no
    longer match), and the digest; nothing else is ever deleted this way."""
    if digest_path(folder).is_file() and Path(folder).is_dir() and \
            not Path(folder).is_symlink():
        shutil.rmtree(folder)
    with contextlib.suppress(FileNotFoundError):
        digest_path(folder).unlink()
