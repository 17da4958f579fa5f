"""The path rule (vsreplay.outputs): nothing outside the destination is touched, inputs are
never written, names are single components, destinations are locked, and only what the
tool created is deleted. Each row of the table is one hostile command line: its exit
status, a part of its one-line message, and the whole arena hashed before and after.
"""

import hashlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vsreplay.cli import main
from vsreplay.errors import InputError
from vsreplay.outputs import (
    MARKER,
    AtomicDir,
    DestinationLock,
    check_destination,
    rename_noreplace,
    single_component,
    write_file_atomic,
)


def snapshot(root):
    """Every path below ``root`` (hidden ones too) -> its kind and content hash."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            p = Path(dirpath, d)
            out[str(p.relative_to(root))] = "link" if p.is_symlink() else "dir"
        for f in filenames:
            p = Path(dirpath, f)
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = "link"
            elif not p.is_file():  # a FIFO or a device: its kind (reading it would block)
                out[rel] = f"special {os.stat(p).st_mode:o}"
            else:
                out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def arena_template(tmp_path_factory, small_book):
    """work/ holds a dataset, a run folder of it, a gate config, result files and a folder
    of someone's own files; the tests run in copies of it with work/ as the cwd."""
    root = tmp_path_factory.mktemp("arena") / "arena"
    work = root / "work"
    work.mkdir(parents=True)
    shutil.copytree(small_book, work / "ds")
    import pyarrow.parquet as pq

    truth = pq.read_table(work / "ds/truth.parquet").to_pandas()
    corners = np.stack([truth[[f"corner{i}_{c}" for i in range(4) for c in "uv"]].to_numpy()])
    np.savetxt(work / "corners.txt", corners[0])
    (work / "init.txt").write_text("10 10\n100 10\n100 80\n10 80\n")
    (work / "gate.toml").write_text("[metrics.contour_error_mean_px]\nmax = 5.0\n")
    precious = root / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work\n")
    (work / "mine").mkdir()
    (work / "mine" / "notes.txt").write_text("keep me\n")
    cwd = os.getcwd()
    try:
        os.chdir(work)
        assert main(["score", "ds", "--external", "corners.txt", "--name", "ext",
                     "--out", "runs"]) == 0
    finally:
        os.chdir(cwd)
    return root


@pytest.fixture
def arena(arena_template, tmp_path, monkeypatch):
    root = tmp_path / "arena"
    shutil.copytree(arena_template, root, symlinks=True)
    monkeypatch.chdir(root / "work")
    return root


# one row per case: id, argv (run in work/; {root} is the arena), message part
REFUSED = [
    ("name-absolute", ["score", "ds", "--external", "corners.txt", "--name", "{root}/precious",
                       "--out", "runs"], "--name"),
    ("name-dotdot", ["score", "ds", "--external", "corners.txt", "--name", "../..",
                     "--out", "runs"], "expected a plain name"),
    ("name-dot", ["score", "ds", "--external", "corners.txt", "--name", ".",
                  "--out", "runs"], "expected a plain name"),
    ("name-hidden", ["score", "ds", "--external", "corners.txt", "--name", ".ext.lock",
                     "--out", "runs"], "no leading dot"),
    ("name-slash", ["score", "ds", "--external", "corners.txt", "--name", "a/b",
                    "--out", "runs"], "one path component"),
    ("name-is-tracker", ["score", "ds", "--external", "corners.txt", "--name", "seed",
                         "--tracker", "seed", "--out", "runs"], "also given as --tracker"),
    ("images-dotdot", ["score", "--images", "..", "--init", "init.txt", "--tracker", "seed"],
     "is inside the input .."),
    ("score-into-dataset", ["score", "ds", "--tracker", "seed", "--out", "ds"],
     "is inside the input ds"),
    ("score-root-holds-dataset", ["score", "ds", "--tracker", "seed", "--out", "."],
     "contains the input ds"),
    ("rescore-without-force", ["score", "ds", "--external", "corners.txt", "--name", "ext",
                               "--out", "runs"], "already exists; use --force"),
    ("report-over-run-json", ["report", "runs/ds/ext", "--out", "runs/ds/ext/run.json"],
     "is inside the input"),
    ("junit-over-config", ["gate", "runs", "--config", "gate.toml", "--junit", "gate.toml"],
     "is inside the input gate.toml"),
    ("markdown-into-run", ["gate", "runs", "--config", "gate.toml", "--markdown",
                           "runs/ds/ext/x.md"], "is inside the input"),
    ("junit-equals-markdown", ["gate", "runs", "--config", "gate.toml", "--junit", "o.xml",
                               "--markdown", "o.xml"], "give two files"),
    ("sheet-over-frame", ["synth", "info", "ds", "--sheet", "ds/frames/000001.png"],
     "is inside the input ds"),
    ("sheet-not-png", ["synth", "info", "ds", "--sheet", "x.txt"], "expected a .png"),
    ("generate-into-dataset", ["synth", "generate", "book-clean", "--frames", "2", "--size",
                               "64x48", "--out", "ds/nested"], "inside the vsreplay dataset"),
    ("generate-into-run", ["synth", "generate", "book-clean", "--frames", "2", "--size",
                           "64x48", "--out", "runs/ds/ext/x"], "inside the vsreplay dataset"),
    ("generate-over-folder", ["synth", "generate", "book-clean", "--frames", "2", "--size",
                              "64x48", "--out", "mine"], "already exists"),
    ("generate-force-over-folder", ["synth", "generate", "book-clean", "--frames", "2",
                                    "--size", "64x48", "--out", "mine", "--force"],
     "is not a vsreplay dataset"),
    ("generate-under-file", ["synth", "generate", "book-clean", "--frames", "2", "--size",
                             "64x48", "--out", "gate.toml/x"], "is a file, not a folder"),
    ("generate-under-sys", ["synth", "generate", "book-clean", "--frames", "2", "--size",
                            "64x48", "--out", "/sys/vsreplay-test"], "/sys/vsreplay-test"),
    ("report-under-file", ["report", "runs", "--out", "gate.toml/r.html"], "is a file"),
    ("demo-other-spec", ["demo", "--frames", "2", "--out", "ds"], "already exists"),
]


@pytest.mark.parametrize("argv, message", [r[1:] for r in REFUSED], ids=[r[0] for r in REFUSED])
def test_refused_commands_touch_nothing(arena, capsys, argv, message):
    before = snapshot(arena)
    argv = [a.replace("{root}", str(arena)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.rsplit("\r", 1)[-1]  # after an erased progress bar
    assert err.count("\n") == 1 and err.startswith("vsreplay: error: ")
    assert "Traceback" not in err
    if message:
        assert message in err, err
    assert snapshot(arena) == before


def test_report_over_its_config_names_it(arena, capsys):
    # the config is not an input of report: writing the report there replaces a file the
    # user asked to replace (no rule broken), so this is allowed and must work
    assert main(["report", "runs", "--out", "gate.toml"]) == 0
    assert Path("gate.toml").read_text().startswith("<!DOCTYPE html>")


def test_force_refuses_to_replace_a_folder_that_is_not_a_run(arena, capsys):
    Path("runs/ds/foreign").mkdir()
    Path("runs/ds/foreign/data.csv").write_text("1,2\n")
    before = snapshot(arena)
    assert main(["score", "ds", "--external", "corners.txt", "--name", "foreign",
                 "--out", "runs", "--force"]) == 2
    assert "is not a vsreplay run folder" in capsys.readouterr().err
    assert snapshot(arena) == before


def test_force_replaces_only_a_run_folder_and_only_when_complete(arena, capsys):
    run = Path("runs/ds/ext")
    import json

    old = json.loads((run / "run.json").read_text())
    assert main(["score", "ds", "--external", "corners.txt", "--name", "ext", "--out", "runs",
                 "--force"]) == 0
    new = json.loads((run / "run.json").read_text())
    assert old["tracker"]["config"]["results_file"] != new["tracker"]["config"]["results_file"]
    assert new["tracker"]["config"]["results_file"] == str(Path("corners.txt").resolve())
    assert new["summary"]["contour_error_mean_px"] == old["summary"]["contour_error_mean_px"]
    assert sorted(p.name for p in run.parent.iterdir()) == ["ext"]  # no partial, no lock
    assert (arena / "precious" / "thesis.tex").read_text() == "years of work\n"


def test_a_folder_that_appears_during_generation_is_kept(arena, capsys):
    from helpers import make_dataset

    out = Path("late").resolve()

    def appear(n):
        if n == 1:
            out.mkdir()
            (out / "theirs.txt").write_text("appeared meanwhile\n")

    with pytest.raises(InputError, match="already exists"):
        make_dataset(arena / "work", "book-clean", ["frames=3", "camera.width=64",
                                                     "camera.height=48", "camera.fx=60.0",
                                                     "camera.fy=60.0"], sub="late",
                     progress=appear)
    assert (out / "theirs.txt").read_text() == "appeared meanwhile\n"
    assert sorted(p.name for p in out.iterdir()) == ["theirs.txt"]
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".late")]


def test_a_second_writer_fails_while_the_first_holds_the_lock(arena, capsys):
    before = snapshot(arena)
    with DestinationLock(Path("new")):
        assert main(["synth", "generate", "book-clean", "--frames", "2", "--size", "64x48",
                     "--out", "new"]) == 2
    err = capsys.readouterr().err
    assert "is being written by another vsreplay process" in err
    assert snapshot(arena) == before


def test_two_concurrent_generations_one_wins_one_fails_clearly(arena):
    import signal

    cmd = [sys.executable, "-m", "vsreplay.cli", "synth", "generate", "book-clean",
           "--frames", "20", "--size", "160x120", "--out", "twice", "--quiet"]
    first = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not Path(".twice.lock").exists():
            time.sleep(0.005)
        first.send_signal(signal.SIGSTOP)  # frozen while it holds the destination
        second = subprocess.run(cmd, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        first.send_signal(signal.SIGCONT)
    first_err = first.communicate(timeout=120)[1]
    assert first.returncode == 0, first_err
    assert second.returncode == 2, second.stderr
    assert "being written by another vsreplay process" in second.stderr
    assert main(["synth", "validate", "twice"]) == 0
    assert not [p for p in Path().iterdir() if p.name.startswith(".twice")]


def test_a_symlinked_destination_is_refused_and_left(arena, capsys):
    os.symlink(arena / "work" / "ds", "link")
    before = snapshot(arena)
    assert main(["synth", "generate", "book-clean", "--frames", "2", "--size", "64x48",
                 "--out", "link", "--force"]) == 2
    assert "is a symbolic link" in capsys.readouterr().err
    assert snapshot(arena) == before


def test_killed_runs_partials_are_removed_foreign_lookalikes_kept(arena, capsys):
    dead = Path("runs/ds/.ext.partial-999999999")
    dead.mkdir()
    (dead / MARKER).write_text("vsreplay partial output\n")
    (dead / "run.json").write_text("{}")
    foreign = Path("runs/ds/.ext.partial-1")
    foreign.mkdir()
    (foreign / "mine.txt").write_text("not vsreplay's\n")
    assert main(["score", "ds", "--external", "corners.txt", "--name", "ext", "--out", "runs",
                 "--force"]) == 0
    assert not dead.exists()
    assert (foreign / "mine.txt").read_text() == "not vsreplay's\n"


def test_demo_reuses_a_dataset_of_the_same_spec(arena, capsys, tmp_path):
    from vsreplay.synth.generate import generate
    from vsreplay.synth.scenarios import load_scenario

    spec, path = load_scenario("book-clean", ["frames=2", "camera.width=64",
                                              "camera.height=48", "camera.fx=60.0",
                                              "camera.fy=60.0"])
    from vsreplay.jobs import same_dataset as _same_dataset

    out = generate(spec, tmp_path / "d", base_dir=path.parent)
    assert _same_dataset(out, spec)
    other, _ = load_scenario("book-clean", ["frames=3"])
    assert not _same_dataset(out, other)
    assert not _same_dataset(arena / "work" / "mine", spec)


# ---------------------------------------------------------------- the rule's functions


@pytest.mark.parametrize("name", ["", ".", "..", "a/b", "/abs", "..\\x", ".hidden", " pad",
                                  "x\0y", "n" * 201])
def test_single_component_refuses(name):
    with pytest.raises(InputError, match="expected a plain name"):
        single_component(name, "--name")


@pytest.mark.parametrize("name", ["seed", "ecc", "my-tracker_2", "résumé", "a.b"])
def test_single_component_accepts(name):
    assert single_component(name, "--name") == name


def test_check_destination_both_directions(tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "f").write_text("x")
    with pytest.raises(InputError, match="is inside the input"):
        check_destination(tmp_path / "in" / "out", [tmp_path / "in"])
    with pytest.raises(InputError, match="is inside the input"):
        check_destination(tmp_path / "in" / "f", [tmp_path / "in" / "f"])
    with pytest.raises(InputError, match="contains the input"):
        check_destination(tmp_path, [tmp_path / "in" / "f"])
    # through a symlinked parent: compared as resolved paths
    os.symlink(tmp_path / "in", tmp_path / "alias")
    with pytest.raises(InputError, match="is inside the input"):
        check_destination(tmp_path / "alias" / "x", [tmp_path / "in"])
    assert check_destination(tmp_path / "elsewhere", [tmp_path / "in"]) == \
        tmp_path / "elsewhere"


def test_rename_noreplace_never_replaces(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()  # an empty folder: plain rename(2) would replace it
    with pytest.raises(FileExistsError):
        rename_noreplace(tmp_path / "a", tmp_path / "b")
    assert (tmp_path / "a").is_dir() and (tmp_path / "b").is_dir()
    rename_noreplace(tmp_path / "a", tmp_path / "c")
    assert (tmp_path / "c").is_dir() and not (tmp_path / "a").exists()


def test_atomic_dir_leaves_nothing_after_an_error(tmp_path):
    with pytest.raises(RuntimeError), AtomicDir(tmp_path / "out") as out:
        (out.tmp / "half.bin").write_bytes(b"123")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_dir_replace_swaps_whole(tmp_path):
    dest = tmp_path / "out"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    with AtomicDir(dest, replace=lambda p: True) as out:
        (out.tmp / "new.txt").write_text("new")
        out.commit()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert sorted(p.name for p in dest.iterdir()) == ["new.txt"]


def test_write_file_atomic_refuses_a_folder_and_replaces_a_file(tmp_path):
    (tmp_path / "dir").mkdir()
    with pytest.raises(InputError, match="is not a file"):
        write_file_atomic(tmp_path / "dir", "x")
    write_file_atomic(tmp_path / "f.txt", "one")
    write_file_atomic(tmp_path / "f.txt", b"two")
    assert (tmp_path / "f.txt").read_text() == "two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "f.txt"]


def test_lock_is_exclusive_between_two_holders(tmp_path):
    with DestinationLock(tmp_path / "x"):
        with pytest.raises(InputError, match="being written by another"):
            DestinationLock(tmp_path / "x").acquire()
    with DestinationLock(tmp_path / "x"):  # released: free again
        pass
    assert list(tmp_path.iterdir()) == []
