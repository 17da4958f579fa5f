"""Hostile trackers through the CLI, one row a case: a Python plug-in or a TraX process that
cannot be imported, refuses its options, raises, returns the wrong shape or NaN, loops
forever, exits, hangs, never answers or speaks garbage. A set-up problem is exit 2 with one
line; a per-frame problem is a scored failure with the reason in frames.parquet, the run
folder complete; each within its time-out; no process the command started survives it."""

import json
import os
import sys
import time
from pathlib import Path

import pytest

from vsreplay.cli import main
from vsreplay.replay.runfolder import read_run

HERE = Path(__file__).parent
FRAMES = 5  # small_book


def _trackers_file(tmp_path):
    script = HERE / "trax_hostile.py"
    lines = []
    for mode in ("good", "exits", "hangs", "noisy", "garbles", "silent"):
        lines += [f"[trax.{mode}]", f"command = [{json.dumps(sys.executable)}, "
                  f"{json.dumps(str(script))}, {json.dumps(mode)}]",
                  "timeout_s = 1.0", "start_timeout_s = 2.0", ""]
    lines += ["[trax.missing]", 'command = ["no-such-tracker-program"]', ""]
    path = tmp_path / "trackers.toml"
    path.write_text("\n".join(lines))
    return path


def _state(pid):
    """The process's state letter, or None when it is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return None


def _our_zombies():
    me = os.getpid()
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] == "Z" and int(fields[1]) == me:
            out.append(stat.parent.name)
    return out


CASES = [  # id, tracker, exit status, the message (stderr for 2, error_raised for 0)
    ("import-error", "broken_plugin:Factory", 2,
     "cannot import module 'broken_plugin': RuntimeError: broken at import"),
    ("no-such-attribute", "hostile_trackers:Nothing", 2,
     "module 'hostile_trackers' has no attribute 'Nothing'"),
    ("factory-refuses", "hostile_trackers:refuses?x=1", 2,
     "the factory raised ValueError: this factory refuses every option"),
    ("not-a-tracker", "hostile_trackers:NotATracker", 2, "without a track() method"),
    ("bad-option", "seed?edge_treshold=8", 2, "did you mean edge_threshold"),
    ("raises-in-init", "hostile_trackers:RaisesInInit", 0, "RuntimeError: cannot start"),
    ("raises-in-track", "hostile_trackers:RaisesInTrack", 0, "RuntimeError: diverged"),
    ("wrong-shape", "hostile_trackers:WrongShape", 0, "contour of shape (10, 2), expected ("),
    ("nan", "hostile_trackers:NaNs", 0, "contour not finite"),
    ("loops-in-track", "hostile_trackers:LoopsInTrack", 0,
     "TrackerTimeout: track took longer than 1 s"),
    ("loops-in-init", "hostile_trackers:LoopsInInit", 0,
     "TrackerTimeout: init took longer than 1 s"),
    ("trax-missing", "trax:missing", 2, "command 'no-such-tracker-program': not found"),
    ("trax-unknown", "trax:nosuch", 2, "defines no [trax.nosuch]"),
    ("trax-exits", "trax:exits", 0, "the process exited with status 3"),
    ("trax-hangs", "trax:hangs", 0, "TraX frame: no answer within 1 s; the process was killed"),
    ("trax-garbles", "trax:garbles", 0, "TraX frame: no answer within 1 s"),
    ("trax-silent", "trax:silent", 0, "TraX start: no answer within 2 s"),
    ("trax-noisy", "trax:noisy", 0, None),  # its stdout is not the protocol's: it tracks
]


@pytest.mark.parametrize("tracker, status, message", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_a_hostile_tracker_gives_its_documented_outcome(small_book, tmp_path, monkeypatch,
                                                        capsys, tracker, status, message):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(HERE))
    (tmp_path / "broken_plugin.py").write_text("raise RuntimeError('broken at import')\n")
    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("HOSTILE_PIDS", str(pids))
    trackers = _trackers_file(tmp_path)
    t0 = time.monotonic()
    rc = main(["score", str(small_book), "--tracker", tracker, "--trackers-file", str(trackers),
               "--tracker-timeout", "1", "--out", str(tmp_path / "runs")])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err.rsplit("\r", 1)[-1]
    assert rc == status, err
    if status == 2:
        assert err.count("\n") == 1 and err.startswith("vsreplay: error: "), err
        assert message in err, err
        assert not (tmp_path / "runs").exists()  # nothing written
    else:
        runs = list((tmp_path / "runs").glob("*/*/run.json"))
        assert len(runs) == 1
        run, df = read_run(runs[0].parent)
        assert len(df) == FRAMES and list(df["frame"]) == list(range(FRAMES))
        if message is None:  # it echoes the first polygon: no error, every answer read
            assert set(df["error_raised"]) == {""}
            assert (df["status"] == "tracking").sum() >= 2
        else:
            assert run["summary"]["failures"]["value"] >= 1
            reasons = [r for r in df["error_raised"] if r]
            assert reasons and all(message in r for r in reasons), reasons
        # every time-out is 1-2 s and a failure skips 5 frames: well under 15 s in all
        assert elapsed < 15.0
    # no process the command started is left, nor a zombie of ours
    for f in pids.glob("*.pid"):
        pid = int(f.read_text())
        assert _state(pid) in (None, "Z"), f"process {pid} ({tracker}) survived"
    assert _our_zombies() == []


def test_a_trax_tracker_is_restarted_after_it_died(small_book, tmp_path, monkeypatch):
    """Its process exits on its 2nd frame: frame 2 fails, frame 3 starts a new process (no
    skip here), which tracks frame 4; both processes are gone at the end."""
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.registry import resolve
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    monkeypatch.setenv("HOSTILE_PIDS", str(tmp_path))
    entry = resolve("trax:exits", _trackers_file(tmp_path))
    rows, _ = run_tracker(entry, open_dataset(small_book), FailureProtocol(skip=0))
    assert [r["event"] for r in rows] == ["init", "track", "track", "init", "track"]
    assert [r["failure"] for r in rows] == [False, False, True, False, False]
    assert "exited with status 3" in rows[2]["error_raised"]
    pids = [int(f.read_text()) for f in tmp_path.glob("*.pid")]
    assert len(pids) == 2 and all(_state(p) in (None, "Z") for p in pids)
    assert _our_zombies() == []
