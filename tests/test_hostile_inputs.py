"""Hostile input, one row a case, each run as the user runs it (a new process): exit status 2,
one line on stderr that names the file, field or frame, no traceback, nothing in the arena
changed, within 10 s and 1 GB of memory (the child's wall time and peak RSS, measured).

The cases: results files with more frames or samples than the dataset, none, a .npy header
promising 146 TiB, a FIFO or /dev/zero; run folders holding text where numbers belong, no
rows, or frames past the dataset; ``--set`` and manifests nested 5000 deep; image sizes out
of range; a replay run with NaN, infinite or absurd contours, or whose dataset no longer
validates; exports to /proc; a sweep's results that are not Parquet; Dask addresses that
answer as an HTTP or SSH server, or not at all; URDFs too large or with 10,000 links; a
sweep of 10^9 sequences; a sweep whose trajectory is a FIFO or a file outside its folder;
a relative gate against a baseline scored on another dataset.
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pandas as pd
import pytest
from helpers import make_dataset
from test_path_safety import snapshot

SECONDS, MEGABYTES = 10.0, 1024


def _server(reply):
    """A loopback TCP server that sends ``reply`` on each connection (None: nothing, it
    only listens); returns its port."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(8)

    def serve():
        while True:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            if reply:
                conn.sendall(reply)
            threading.Timer(30, conn.close).start()

    threading.Thread(target=serve, daemon=True).start()
    return sock.getsockname()[1]


@pytest.fixture(scope="module")
def arena_template(tmp_path_factory, small_book):
    root = tmp_path_factory.mktemp("hostile_inputs") / "arena"
    root.mkdir()
    shutil.copytree(small_book, root / "ds")
    T, N = 5, 1024
    run = [sys.executable, "-m", "vsreplay.cli"]
    subprocess.run([*run, "score", "ds", "--tracker", "klt", "--out", "runs"], cwd=root,
                   check=True, capture_output=True)
    other = make_dataset(root, "book-clean", ["frames=5", "camera.width=320",
                                              "camera.height=240", "camera.fx=300.0",
                                              "camera.fy=300.0", "seed=99"], sub="other")
    subprocess.run([*run, "score", str(other), "--tracker", "klt", "--out", "base"], cwd=root,
                   check=True, capture_output=True)
    # results files
    np.save(root / "more_frames.npy", np.zeros((T + 1, N, 2)))
    np.save(root / "more_samples.npy", np.zeros((T, N + 1, 2)))
    np.save(root / "no_frames.npy", np.zeros((0, N, 2)))
    (root / "empty.txt").write_text("# nothing\n")
    header = np.lib.format.header_data_from_array_1_0(np.zeros((1, 1, 2)))
    header["shape"] = (10**8, 10**5, 2)  # 146 TiB of float64
    with open(root / "huge.npy", "wb") as f:
        np.lib.format.write_array_header_1_0(f, header)
        f.write(b"\0" * 64)
    # run folders with what they should not hold
    src = root / "runs" / "ds" / "klt"
    for name, edit in (
            ("text-value", lambda r, df: r["summary"]["contour_error_mean_px"].update(
                value="0.1")),
            ("text-frames", lambda r, df: r["dataset"].update(frames="5")),
            ("no-rows", None), ("past-the-end", None), ("text-column", None)):
        dst = root / "runs" / "ds" / name
        shutil.copytree(src, dst)
        r = json.loads((dst / "run.json").read_text())
        df = pd.read_parquet(dst / "frames.parquet")
        if edit is not None:
            edit(r, df)
        elif name == "no-rows":
            df = df.iloc[:0]
        elif name == "past-the-end":
            df.loc[df.index[-1], "frame"] = 99
        else:
            df["step_ms"] = df["step_ms"].astype(str)
        (dst / "run.json").write_text(json.dumps(r))
        df.to_parquet(dst / "frames.parquet")
    (root / "gate.toml").write_text("[metrics.contour_error_mean_px]\nmax_relative = 2.0\n")
    (root / "abs.toml").write_text("[metrics.contour_error_mean_px]\nmax = 2.0\n")
    (root / "sweep-gate.toml").write_text("[sweep.metrics.contour_error_mean_px]\n"
                                          "max_mean = 2.0\n")
    # replay runs with bad contours (15 frames: enough to fit an error model), and one
    # whose dataset no longer validates
    longer = make_dataset(root, "book-clean", ["frames=15", "camera.width=320",
                                               "camera.height=240", "camera.fx=300.0",
                                               "camera.fy=300.0"], sub="long")
    subprocess.run([*run, "score", str(longer), "--tracker", "klt", "--out", "long-runs"],
                   cwd=root, check=True, capture_output=True)
    for name, value in (("nan", np.nan), ("inf", np.inf), ("huge", 1e300)):
        dst = root / f"replay-{name}"
        shutil.copytree(root / "long-runs" / "long" / "klt", dst)
        c = np.load(dst / "contours.npy")
        c[2:] = value
        np.save(dst / "contours.npy", c)
    broken = root / "broken-ds"
    shutil.copytree(small_book, broken)
    subprocess.run([*run, "score", "broken-ds", "--tracker", "klt", "--out", "broken-runs"],
                   cwd=root, check=True, capture_output=True)
    frame = broken / "frames" / "000003.png"
    frame.write_bytes(frame.read_bytes()[:-20])
    # a manifest nested 5000 deep
    deep = root / "deep"
    shutil.copytree(small_book, deep)
    text = (deep / "manifest.json").read_text().rstrip()
    (deep / "manifest.json").write_text(text[:-1] + ', "x": ' + '{"a":' * 5000 + "1"
                                        + "}" * 5000 + "}")
    # a sweep folder whose results are not Parquet
    sw = root / "sweep-spec"
    sw.mkdir()
    (sw / "s.toml").write_text('name = "tiny"\nscenario = "book-clean"\nset = ["frames=2", '
                               '"camera.width=64", "camera.height=48", "camera.fx=60.0", '
                               '"camera.fy=60.0"]\ntrackers = ["klt"]\n')
    subprocess.run([*run, "sweep", "sweep-spec/s.toml", "--out", "sweep", "--workers", "1",
                    "--quiet"], cwd=root, check=True, capture_output=True)
    (root / "sweep" / "results.parquet").write_text("not parquet\n")
    (sw / "big.toml").write_text(
        'name = "big"\nscenario = "book-clean"\ntrackers = ["klt"]\n'
        + "".join(f'[[axes]]\npath = "{p}"\nrange = {{ start = 0, stop = 9, num = 1000 }}\n'
                  for p in ("clutter.density_per_m2", "frames", "seed")))
    # a scenario beside the sweep spec, whose trajectory is a file beside it (or not)
    from vsreplay.synth.scenarios import catalogue_dir

    shutil.copy(catalogue_dir() / "book-clean.toml", sw / "book-clean.toml")
    for name, path in (("fifo", "fifo.tum"), ("outside", "/etc/passwd")):
        (sw / f"{name}.toml").write_text(
            f'name = "{name}"\nscenario = "book-clean.toml"\nset = ["frames=2", '
            f'"trajectory={{ kind = \\"tum\\", path = \\"{path}\\" }}"]\ntrackers = ["klt"]\n')
    # URDFs
    (root / "big.urdf").write_text('<robot name="b">' + " " * (5 << 20) + "</robot>")
    n = 10000
    (root / "chain.urdf").write_text(
        '<robot name="c">' + "".join(f'<link name="l{i}"/>' for i in range(n + 1))
        + "".join(f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child '
                  f'link="l{i + 1}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" '
                  f'velocity="1" effort="1"/></joint>' for i in range(n)) + "</robot>")
    return root


@pytest.fixture
def arena(arena_template, tmp_path):
    root = tmp_path / "arena"
    shutil.copytree(arena_template, root, symlinks=True)
    os.mkfifo(root / "fifo.txt")  # (copytree does not copy FIFOs)
    os.mkfifo(root / "sweep-spec" / "fifo.tum")
    return root


PORTS = {}


def _port(kind):
    if kind not in PORTS:
        PORTS[kind] = _server({"http": None, "ssh": b"SSH-2.0-OpenSSH_9.2\r\n",
                               "banner": b"HTTP/1.1 400 Bad Request\r\n\r\n"}[kind])
    return PORTS[kind]


DEEP_KEY = ".".join(["a"] * 5000)
CASES = [  # id, argv (PORT:kind is a loopback server's port), message part
    ("external-more-frames", ["score", "ds", "--external", "more_frames.npy"],
     "more_frames.npy: shape (6, 1024, 2): expected (5, 1024, 2)"),
    ("external-more-samples", ["score", "ds", "--external", "more_samples.npy"],
     "shape (5, 1025, 2): expected (5, 1024, 2)"),
    ("external-no-frames", ["score", "ds", "--external", "no_frames.npy"],
     "shape (0, 1024, 2): expected (5, 1024, 2)"),
    ("external-no-records", ["score", "ds", "--external", "empty.txt"],
     "empty.txt: no records; expected one per frame"),
    ("external-146-TiB-header", ["score", "ds", "--external", "huge.npy"],
     "huge.npy: truncated: 192 bytes, expected 160000000000128 for tracked contours"),
    ("external-fifo", ["score", "ds", "--external", "fifo.txt"], "expected a regular file"),
    ("external-dev-zero", ["score", "ds", "--external", "/dev/zero"],
     "expected a regular file"),
    ("report-text-value", ["report", "runs/ds/text-value", "--out", "r.html"],
     "field 'summary.contour_error_mean_px.value': expected a number or null, found a "
     "string '0.1'"),
    ("gate-text-value", ["gate", "runs/ds/text-value", "--config", "abs.toml"],
     "expected a number or null"),
    ("report-text-frames", ["report", "runs/ds/text-frames", "--out", "r.html"],
     "field 'dataset.frames': expected a frame count, found \"5\""),
    ("report-text-column", ["report", "runs/ds/text-column", "--out", "r.html"],
     "frames.parquet: column 'step_ms': expected numbers, found "),
    ("report-no-rows", ["report", "runs/ds/no-rows", "--out", "r.html"],
     "frames.parquet: 0 rows; expected one per frame of the run's dataset (5)"),
    ("report-frame-past-the-end", ["report", "runs/ds/past-the-end", "--out", "r.html"],
     "frames.parquet: column 'frame': expected 0..4 in order"),
    ("set-5000-deep", ["synth", "generate", "book-clean", "--set", f"{DEEP_KEY}=1"],
     "a key path of 5000 parts; the limit is 64"),
    ("set-value-5000-deep", ["synth", "generate", "book-clean", "--set",
                             "frames=" + "[" * 5000 + "]" * 5000],
     "a value nested deeper than Python can parse"),
    ("manifest-5000-deep", ["score", "deep", "--tracker", "klt"],
     "deep/manifest.json: not valid JSON: nested deeper than Python can parse"),
    ("export-manifest-5000-deep", ["export", "deep", "--out", "x"],
     "not valid JSON: nested deeper than Python can parse"),
    ("size-too-small", ["synth", "generate", "book-clean", "--size", "8x8"],
     "--size 8x8: expected at least 16x16"),
    ("set-width-too-small", ["synth", "generate", "book-clean", "--set", "camera.width=8"],
     "field 'camera.width': Input should be greater than or equal to 16"),
    ("size-too-large", ["synth", "generate", "book-clean", "--size", "5000x5000"],
     "field 'camera.width': Input should be less than or equal to 4096"),
    ("replay-nan-contours", ["servo", "book-hybrid", "--source", "replay:replay-nan"],
     "contours.npy: frame 2 is tracked (frames.parquet) but its contour is not finite"),
    ("replay-inf-contours", ["servo", "book-hybrid", "--source", "replay:replay-inf"],
     "frame 2 is tracked"),
    ("replay-huge-contours", ["servo", "book-hybrid", "--source", "replay:replay-huge"],
     "frame 2 is tracked"),
    ("replay-dataset-broken", ["servo", "book-hybrid", "--source",
                               "replay:broken-runs/broken-ds/klt"],
     "its dataset does not validate"),
    ("export-dataset-that-does-not-validate", ["export", "broken-ds", "--out", "x"],
     "frames/000003.png (frame 3): truncated"),
    ("export-run-whose-dataset-does-not-validate", ["export", "broken-runs/broken-ds/klt",
                                                    "--out", "x"],
     "frames/000003.png (frame 3): truncated"),
    ("export-to-proc", ["export", "ds", "--out", "/proc/vsreplay-x"],
     "--out /proc/vsreplay-x: cannot create the folder"),
    ("report-sweep-not-parquet", ["report", "sweep", "--out", "r.html"],
     "results.parquet: cannot read the sweep's results (not a Parquet table?)"),
    ("gate-sweep-not-parquet", ["gate", "sweep", "--config", "sweep-gate.toml"],
     "cannot read the sweep's results"),
    ("scheduler-silent-http", ["sweep", "sweep-spec/s.toml", "--out", "s2", "--scheduler",
                               "tcp://127.0.0.1:PORT:http"],
     "sent no Dask handshake within 3 s of connecting: not a Dask scheduler"),
    ("scheduler-ssh-banner", ["sweep", "sweep-spec/s.toml", "--out", "s2", "--scheduler",
                              "tcp://127.0.0.1:PORT:ssh"],
     "answered b'SSH-2.0-'..., not a Dask scheduler's handshake"),
    ("scheduler-http-banner", ["sweep", "sweep-spec/s.toml", "--out", "s2", "--scheduler",
                               "tcp://127.0.0.1:PORT:banner"],
     "not a Dask scheduler's handshake"),
    ("urdf-too-large", ["servo", "table2-ibvs", "--robot", "big.urdf"],
     "big.urdf: URDF file of"),
    ("urdf-10000-links", ["servo", "table2-ibvs", "--robot", "chain.urdf"],
     "chain.urdf: 10001 links and 10000 joints; the limit is 64 of each"),
    ("sweep-10e9-sequences", ["sweep", "sweep-spec/big.toml", "--dry-run"],
     "1000000000 sequences, more than the limit 10000"),
    ("sweep-fifo-trajectory", ["sweep", "sweep-spec/fifo.toml", "--dry-run"],
     "fifo.tum: cannot read TUM trajectory: expected a regular file"),
    ("sweep-outside-file", ["sweep", "sweep-spec/outside.toml", "--dry-run"],
     "trajectory.path '/etc/passwd': outside the spec's folder"),
    ("gate-baseline-other-dataset", ["gate", "runs/ds/klt", "--config", "gate.toml",
                                     "--baseline", "base/other/klt"],
     "scored on another dataset than the run"),
]


def _argv(argv):
    out = []
    for a in argv:
        if "PORT:" in a:
            head, kind = a.split("PORT:")
            a = f"{head}{_port(kind)}"
        out.append(a)
    return out


# A fork of the test process would inherit its memory high-water mark (Linux folds the old
# mm's peak into ``ru_maxrss`` at exec: every row read ~1.2 GB once pytest had grown), so
# the CLI is forked from this small launcher, which reports its child's own peak.
LAUNCHER = """
import os, sys
rss_path, argv = sys.argv[1], sys.argv[2:]
pid = os.fork()
if pid == 0:
    os.execv(argv[0], argv)
_, status, usage = os.wait4(pid, 0)
with open(rss_path, "w") as f:
    f.write(str(usage.ru_maxrss))
sys.exit(os.waitstatus_to_exitcode(status))
"""


def _run(argv, cwd, err_path, timeout_s=60):
    """Run the CLI as a new process: ``(exit status, seconds, peak RSS MB)``."""
    return _launch([sys.executable, "-m", "vsreplay.cli", *argv], cwd, err_path, timeout_s)


def _launch(cmd, cwd, err_path, timeout_s=60):
    """Run ``cmd``: ``(exit status, seconds, peak RSS MB)``, the child's own figures
    (``wait4`` in a small launcher); its process group killed after ``timeout_s``."""
    rss_path = err_path.with_name("rss_kb")
    with open(err_path, "wb") as err:
        t0 = time.monotonic()
        proc = subprocess.Popen([sys.executable, "-c", LAUNCHER, str(rss_path), *cmd],
                                cwd=cwd,
                                stdout=subprocess.DEVNULL, stderr=err,
                                start_new_session=True)
        watchdog = threading.Timer(timeout_s, lambda: os.killpg(proc.pid, signal.SIGKILL))
        watchdog.start()
        try:
            rc = proc.wait()
        finally:
            watchdog.cancel()
    return rc, time.monotonic() - t0, int(rss_path.read_text()) / 1024


def test_peak_rss_is_the_childs_own_not_the_test_process(tmp_path):
    ballast = np.ones(400 * 2**20 // 8)  # 400 MB touched here, in the test process
    child = "import numpy as np; a = np.ones(200 * 2**20 // 8)"  # 200 MB in the child
    rc, _, rss_mb = _launch([sys.executable, "-c", child], tmp_path, tmp_path / "stderr")
    assert rc == 0
    assert 200 < rss_mb < 320, f"{rss_mb:.0f} MB"  # 200 MB array + interpreter and numpy
    del ballast


@pytest.mark.parametrize("argv, message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_input_is_one_line_exit_2_and_touches_nothing(arena, tmp_path, argv,
                                                              message):
    before = snapshot(arena)
    rc, seconds, rss_mb = _run(_argv(argv), arena, tmp_path / "stderr")
    err = (tmp_path / "stderr").read_text()
    assert rc == 2, err
    line = err.rsplit("\r", 1)[-1]
    assert line.count("\n") == 1 and line.startswith("vsreplay: error: "), err
    assert "Traceback" not in err
    assert message in line, line
    assert snapshot(arena) == before
    assert seconds < SECONDS, f"{seconds:.1f} s"
    assert rss_mb < MEGABYTES, f"{rss_mb:.0f} MB"
