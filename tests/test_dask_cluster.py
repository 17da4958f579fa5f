"""Sweeps on a Dask cluster started as a cluster is started: a ``dask scheduler`` process and
``dask worker`` processes on loopback (a free port, every process ended by its pid), the
sweep run through the command line with ``--scheduler``; the same results as the local
pool, byte for byte; a worker killed mid-sweep; a client killed mid-sweep and the sweep
resumed; workers that cannot take part (another vsreplay version, no shared folder)
refused with their reason."""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vsreplay.cli import main

SPEC = ('name = "cluster"\nscenario = "occlusion-sweep"\nset = ["frames=8", "camera.width=160", '
        '"camera.height=120", "camera.fx=150.0", "camera.fy=150.0"]\nseeds = [1, 2, 3]\n'
        'trackers = ["seed", "klt"]\n[[axes]]\nname = "clutter"\n'
        'path = "clutter.density_per_m2"\nvalues = [0.0, 40.0]\n')
#: How long a cluster may take to start, s.
START_S = 90


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def _end(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + 15
    for p in procs:
        try:
            p.wait(max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _workers_seen(address):
    from distributed import Client

    with Client(address, timeout="10s") as client:
        return len(client.scheduler_info()["workers"])


@contextlib.contextmanager
def cluster(n_workers, log_dir, worker_prefix=(), preload=None):
    """``(address, worker processes)`` of a scheduler and ``n_workers`` workers, each one
    thread without a nanny (a killed worker stays dead); all ended at exit."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    log_dir.mkdir(parents=True, exist_ok=True)
    logs = contextlib.ExitStack()
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
            stderr=logs.enter_context(open(log_dir / "scheduler.log", "wb"))))
        workers = []
        for i in range(n_workers):
            extra = ["--preload", str(preload)] if preload else []
            workers.append(subprocess.Popen(
                [*worker_prefix, sys.executable, "-m", "distributed.cli.dask_worker", address,
                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", f"w{i}", *extra],
                env={**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
                stdout=subprocess.DEVNULL,
                stderr=logs.enter_context(open(log_dir / f"worker{i}.log", "wb"))))
        procs += workers
        deadline = time.monotonic() + START_S
        while True:
            try:
                if _workers_seen(address) == n_workers:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"the cluster did not start in {START_S} s: "
                                   + (log_dir / "scheduler.log").read_text()[-500:])
            time.sleep(0.5)
        yield address, workers
    finally:
        _end(procs)
        logs.close()
        left = [p.pid for p in procs if _alive(p.pid)]
        assert left == [], f"processes left: {left}"


@pytest.fixture(scope="module")
def spec_and_local(tmp_path_factory):
    root = tmp_path_factory.mktemp("dask_cluster")
    (root / "sweep.toml").write_text(SPEC)
    assert main(["sweep", str(root / "sweep.toml"), "--out", str(root / "local"),
                 "--workers", "2", "--quiet"]) == 0
    return root


def test_a_sweep_on_a_started_cluster_is_the_local_pools_byte_for_byte(spec_and_local,
                                                                      tmp_path, capsys):
    root = spec_and_local
    capsys.readouterr()
    with cluster(2, tmp_path / "logs") as (address, _):
        assert main(["sweep", str(root / "sweep.toml"), "--out", str(tmp_path / "dask"),
                     "--scheduler", address, "--dry-run"]) == 0
        out = capsys.readouterr().out
        assert "the scheduler sees 2 workers" in out and "w0" in out and "w1" in out
        assert main(["sweep", str(root / "sweep.toml"), "--out", str(tmp_path / "dask"),
                     "--scheduler", address, "--quiet"]) == 0
        assert "12 computed, 0 reused, 0 failed" in capsys.readouterr().out
    assert (tmp_path / "dask" / "results.parquet").read_bytes() == \
        (root / "local" / "results.parquet").read_bytes()


def test_a_killed_worker_s_units_are_run_again_and_the_results_are_the_same(spec_and_local,
                                                                            tmp_path):
    root = spec_and_local
    out = tmp_path / "dask"
    with cluster(2, tmp_path / "logs") as (address, workers):
        proc = subprocess.Popen([sys.executable, "-m", "vsreplay.cli", "sweep",
                                 str(root / "sweep.toml"), "--out", str(out), "--scheduler",
                                 address, "--quiet"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE)
        units = out / "units" / "datasets"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list(units.glob(".*.partial-*")):
            time.sleep(0.05)
        assert list(units.glob(".*.partial-*")), "no unit started"
        os.kill(workers[0].pid, signal.SIGKILL)  # mid-unit
        stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr.decode()[-600:]
    assert b"0 failed" in stdout
    assert (out / "results.parquet").read_bytes() == \
        (root / "local" / "results.parquet").read_bytes()
    # each unit's folder was made once: 6 datasets, 12 runs, and nothing half-made visible
    for sub, n in (("datasets", 6), ("runs", 12)):
        folder = out / "units" / sub
        assert len([p for p in folder.iterdir() if not p.name.startswith(".")]) == n
        assert len(list(folder.glob(".*.digest.json"))) == n  # each finished, once
        assert list(folder.glob(".*.partial-*")) == []  # the killed worker's: cleared


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGKILL])
def test_a_killed_client_s_sweep_resumes_reusing_the_finished_units(spec_and_local,
                                                                    tmp_path, capsys, how):
    root = spec_and_local
    out = tmp_path / "dask"
    with cluster(2, tmp_path / "logs") as (address, _):
        proc = subprocess.Popen([sys.executable, "-m", "vsreplay.cli", "sweep",
                                 str(root / "sweep.toml"), "--out", str(out), "--scheduler",
                                 address, "--quiet"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        runs = out / "units" / "runs"
        deadline = time.monotonic() + 180
        # a finished unit: its digest is written last (a folder without one is recomputed)
        while time.monotonic() < deadline and not (runs.is_dir() and any(
                runs.glob(".*.digest.json"))):
            time.sleep(0.05)
        proc.send_signal(how)
        proc.wait(60)
        assert not (out / "sweep.json").exists()
        capsys.readouterr()
        assert main(["sweep", str(root / "sweep.toml"), "--out", str(out), "--scheduler",
                     address, "--quiet"]) == 0
        line = capsys.readouterr().out.splitlines()[-1]
    computed, reused = int(line.split()[2]), int(line.split()[4])
    assert reused >= 1 and computed + reused == 12 and " 0 failed" in line, line
    assert (out / "results.parquet").read_bytes() == \
        (root / "local" / "results.parquet").read_bytes()


def test_a_worker_of_another_vsreplay_is_refused_with_its_reason(spec_and_local, tmp_path,
                                                                 capsys):
    preload = tmp_path / "other_version.py"
    preload.write_text("import vsreplay\nvsreplay.__version__ = '0.0.0-elsewhere'\n")
    with cluster(1, tmp_path / "logs", preload=preload) as (address, _):
        assert main(["sweep", str(spec_and_local / "sweep.toml"), "--out",
                     str(tmp_path / "dask"), "--scheduler", address, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "worker w0 (tcp://127.0.0.1:" in err
    assert "vsreplay 0.0.0-elsewhere; this sweep: vsreplay 0.1.0" in err
    assert not (tmp_path / "dask" / "sweep.json").exists()


def test_a_worker_without_the_shared_folder_is_refused(spec_and_local, tmp_path, capsys):
    # the worker runs in a mount namespace of its own, where tmp_path is an empty tmpfs: it
    # does not see the sweep folder, as a worker on a machine without the shared file system
    shadow = ["unshare", "--mount", "--propagation", "private", "sh", "-c",
              f'mount -t tmpfs none "{tmp_path}" && exec "$0" "$@"']
    with cluster(1, tmp_path.parent / f"{tmp_path.name}-logs",
                 worker_prefix=shadow) as (address, _):
        assert main(["sweep", str(spec_and_local / "sweep.toml"), "--out",
                     str(tmp_path / "dask"), "--scheduler", address, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"does not see the sweep folder {tmp_path / 'dask'}" in err
    assert "a shared file system" in err
