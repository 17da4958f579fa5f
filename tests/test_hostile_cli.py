"""Hostile input through the CLI, one row a case: exit status 2, one line on stderr that
names the file, field or frame, no traceback, and nothing in the arena changed."""

import json
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pandas as pd
import pytest
from test_path_safety import snapshot

from vsreplay.cli import main


@pytest.fixture(scope="module")
def hostile_template(tmp_path_factory, small_book):
    root = tmp_path_factory.mktemp("hostile") / "arena"
    root.mkdir()
    shutil.copytree(small_book, root / "ds")
    frames = sorted((small_book / "frames").glob("*.png"))
    for name, files in (("imgs", frames), ("mixed", frames[:2]), ("tiny", [])):
        (root / name / "frames").mkdir(parents=True)
        for f in files:
            shutil.copy(f, root / name / "frames" / f.name)
    cv2.imwrite(str(root / "mixed/frames/999999.png"), np.zeros((50, 60, 3), np.uint8))
    for i in range(2):
        cv2.imwrite(str(root / f"tiny/frames/{i}.png"), np.zeros((2, 2), np.uint8))
    (root / "rgba" / "frames").mkdir(parents=True)
    cv2.imwrite(str(root / "rgba/frames/0.png"), np.zeros((40, 40, 4), np.uint8))
    (root / "jpeg" / "frames").mkdir(parents=True)
    _, buf = cv2.imencode(".jpg", np.zeros((40, 40, 3), np.uint8))
    (root / "jpeg/frames/0.png").write_bytes(buf.tobytes())
    (root / "init.txt").write_text("100 60\n200 60\n200 160\n100 160\n")
    (root / "degen.txt").write_text("10 10\n10 10\n10 10\n10 10\n")
    (root / "collinear.txt").write_text("10 10\n20 20\n30 30\n40 40\n")
    (root / "outside.txt").write_text("100 60\n900 60\n200 160\n100 160\n")
    for name, arr in (("bool", np.ones((5, 1024, 2), bool)),
                      ("complex", np.ones((5, 1024, 2), complex)),
                      ("struct", np.zeros((5, 1024, 2), dtype=[("a", "f8")]))):
        np.save(root / f"{name}.npy", arr)
    np.save(root / "pickled.npy", np.array([{"a": 1}] * 5, dtype=object), allow_pickle=True)
    assert main(["score", str(root / "ds"), "--tracker", "klt", "--out",
                 str(root / "runs")]) == 0
    run = root / "runs/ds/klt"
    for name, edit in (("list", lambda r: [1, 2, 3]), ("summary", lambda r: {**r, "summary": 5}),
                       ("deep", None)):
        bad = root / "runs/ds" / f"bad-{name}"
        shutil.copytree(run, bad)
        text = ('{"a":' * 100000 + "1" + "}" * 100000) if edit is None else json.dumps(
            edit(json.loads((run / "run.json").read_text())))
        (bad / "run.json").write_text(text)
    cols = root / "runs/ds/bad-columns"
    shutil.copytree(run, cols)
    pd.read_parquet(cols / "frames.parquet").drop(columns=["event"]).to_parquet(
        cols / "frames.parquet")
    (root / "gate.toml").write_text("[metrics.time_median_ms]\nmax_relative = 2.0\n")
    assert main(["score", str(root / "ds"), "--tracker", "ecc", "--out",
                 str(root / "base")]) == 0
    return root


@pytest.fixture
def hostile(hostile_template, tmp_path, monkeypatch):
    root = tmp_path / "arena"
    shutil.copytree(hostile_template, root)
    monkeypatch.chdir(root)
    return root


CASES = [  # id, argv, message part
    ("images-mixed-sizes", ["score", "--images", "mixed", "--init", "init.txt"],
     "999999.png (frame 2): expected 320x240 with 3 channel(s) like frame 0, found 60x50"),
    ("images-tiny", ["score", "--images", "tiny", "--init", "init.txt"],
     "(frame 0): expected frames of at least 16x16 px, found 2x2"),
    ("images-rgba", ["score", "--images", "rgba", "--init", "init.txt"],
     "expected an 8-bit gray or RGB frame, found a 40x40 8-bit PNG colour type 6 (RGBA)"),
    ("images-jpeg-in-png", ["score", "--images", "jpeg", "--init", "init.txt"],
     "0.png (frame 0): not a decodable image (expected a PNG or PNM file, found a JPEG)"),
    ("init-degenerate", ["score", "--images", "imgs", "--init", "degen.txt"],
     "degen.txt: expected at least 3 distinct contour points (polygon), found 1"),
    ("init-collinear", ["score", "--images", "imgs", "--init", "collinear.txt"],
     "collinear.txt: expected a contour enclosing an area"),
    ("init-outside", ["score", "--images", "imgs", "--init", "outside.txt"],
     "outside.txt:2: point (900, 60) px is outside the 320x240 frames"),
    ("fps-zero", ["score", "--images", "imgs", "--init", "init.txt", "--fps", "0"],
     "--fps 0.0: expected a finite frame rate > 0"),
    ("fps-negative", ["score", "--images", "imgs", "--init", "init.txt", "--fps", "-1"],
     "--fps -1.0: expected a finite frame rate > 0"),
    ("fps-nan", ["score", "--images", "imgs", "--init", "init.txt", "--fps", "nan"],
     "--fps nan"),
    ("fps-inf", ["score", "--images", "imgs", "--init", "init.txt", "--fps", "inf"],
     "--fps inf"),
    ("external-bool", ["score", "ds", "--external", "bool.npy"], "found dtype bool"),
    ("external-complex", ["score", "ds", "--external", "complex.npy"],
     "found dtype complex128"),
    ("external-struct", ["score", "ds", "--external", "struct.npy"],
     "found a structured dtype [("),
    ("external-pickled", ["score", "ds", "--external", "pickled.npy"], "pickled.npy"),
    ("report-list-run", ["report", "runs/ds/bad-list", "--out", "r.html"],
     "run.json: expected a JSON object at the top, found list"),
    ("gate-list-run", ["gate", "runs/ds/bad-list", "--config", "gate.toml",
                       "--baseline", "runs/ds/klt"], "found list"),
    ("report-summary-int", ["report", "runs/ds/bad-summary", "--out", "r.html"],
     "field 'summary'"),
    ("gate-summary-int", ["gate", "runs/ds/bad-summary", "--config", "gate.toml",
                          "--baseline", "runs/ds/klt"], "field 'summary'"),
    ("report-deep-json", ["report", "runs/ds/bad-deep", "--out", "r.html"],
     "nested deeper than Python can parse"),
    ("report-columns", ["report", "runs/ds/bad-columns", "--out", "r.html"],
     "frames.parquet: column 'event' missing"),
    ("gate-other-baseline", ["gate", "runs/ds/klt", "--config", "gate.toml", "--baseline",
                             "base/ds/ecc"], "--baseline base/ds/ecc: is ecc/book-clean"),
]


@pytest.mark.parametrize("argv, message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_cli(hostile, capsys, argv, message):
    before = snapshot(hostile)
    assert main(argv) == 2
    err = capsys.readouterr().err.rsplit("\r", 1)[-1]
    assert err.count("\n") == 1 and err.startswith("vsreplay: error: "), err
    assert "Traceback" not in err
    assert message in err, err
    assert snapshot(hostile) == before


def test_other_baseline_with_the_flag(hostile, capsys):
    assert main(["gate", "runs/ds/klt", "--config", "gate.toml", "--baseline", "base/ds/ecc",
                 "--any-baseline"]) in (0, 1)


def test_synth_list_without_a_catalogue(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("VSREPLAY_DATASETS", str(tmp_path / "none"))
    assert main(["synth", "list"]) == 2
    assert "the scenario catalogue is missing" in capsys.readouterr().err


def test_a_tracker_with_nothing_to_track_is_lost_not_a_crash(hostile, capsys):
    # KLT finds no corners on a blank recording: it starts, and is lost on every frame,
    # each step timed
    blank = hostile / "blank" / "frames"
    blank.mkdir(parents=True)
    for i in range(3):
        cv2.imwrite(str(blank / f"{i}.png"), np.full((240, 320, 3), 128, np.uint8))
    assert main(["score", "--images", "blank", "--init", "init.txt", "--tracker", "klt",
                 "--tracker", "seed", "--out", "o"]) == 0
    df = pd.read_parquet(hostile / "o/blank/klt/frames.parquet")
    assert list(df["event"]) == ["init", "track", "track"]
    assert list(df["status"])[1:] == ["lost", "lost"] and df["step_ms"].iloc[1:].gt(0).all()
    run = json.loads((hostile / "o/blank/klt/run.json").read_text())
    assert run["summary"]["failures_per_100_frames"]["value"] is None  # no truth here
    assert (hostile / "o/blank/seed/run.json").is_file()  # the other tracker still ran
    klt = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("klt"))
    assert klt.split()[1:4] == ["3", "2", "2"]  # frames, lost, longest lost spell


def test_a_tracker_that_cannot_start_is_a_failure_not_a_crash(hostile, capsys):
    # ECC on a contour that covers no pixel once eroded raises in init: frame 0 fails and
    # the recording's other frames are skipped (no truth to re-initialise from)
    (hostile / "tiny.txt").write_text("100 100\n102 100\n101 102\n100.5 101\n")
    assert main(["score", "--images", "imgs", "--init", "tiny.txt", "--tracker", "ecc",
                 "--out", "o2"]) == 0
    df = pd.read_parquet(hostile / "o2/imgs/ecc/frames.parquet")
    assert df["failure"].iloc[0] and "covers no pixel" in df["error_raised"].iloc[0]
    assert set(df["event"].iloc[1:]) == {"skip"}


def test_every_tracker_has_a_step_time_on_a_recording(hostile, capsys):
    assert main(["score", "--images", "imgs", "--init", "init.txt", "--tracker", "seed",
                 "--tracker", "klt", "--tracker", "ecc", "--out", "o"]) == 0
    for name in ("seed", "klt", "ecc"):
        run = json.loads((hostile / "o/imgs" / name / "run.json").read_text())
        assert run["summary"]["time_median_ms"]["value"] > 0, name
        assert run["summary"]["precision_at_2px"]["value"] is None, name


def test_the_help_lists_the_registered_trackers(capsys):
    from vsreplay.replay.registry import BUILTINS

    with pytest.raises(SystemExit):
        main(["score", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    contour = [n for n, e in BUILTINS.items() if e.capabilities.output == "contour"]
    assert f"built in ({', '.join(contour)})" in text and contour[0] == "seed"


def test_every_option_has_help():
    from vsreplay.cliargs import build_parser as _parser

    def walk(p):
        for a in p._actions:
            if a.option_strings and a.dest != "help":
                assert a.help, f"{p.prog} {a.option_strings}"
            if hasattr(a, "choices") and isinstance(a.choices, dict):
                for sub in a.choices.values():
                    walk(sub)
    walk(_parser())


def test_a_reader_that_leaves_early_gets_no_traceback(tmp_path):
    # `vsreplay sweep SPEC --dry-run | true`: the reader is gone before the first line (a
    # reader that leaves after some lines, `| head -1`, races the writer: the lines may
    # all fit in the pipe first)
    proc = subprocess.run(f"{sys.executable} -m vsreplay.cli sweep "
                          f"datasets/sweeps/occlusion-clutter.toml --out {tmp_path / 'o'} "
                          f"--dry-run | true; exit ${{PIPESTATUS[0]}}",
                          shell=True, executable="/bin/bash", capture_output=True, text=True,
                          timeout=120)
    assert proc.stderr == "" and proc.returncode == 141
    assert not (tmp_path / "o").exists()
