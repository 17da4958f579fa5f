"""`vsreplay servo`: runs, run folders, and every bad input a clear line with exit 2."""

import json
import os

import numpy as np
import pandas as pd
import pytest

from vsreplay.cli import main


def _err(capsys):
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


BAD = [  # id, argv, message part
    ("unknown-law", ["servo", "tetrahedron-table1", "--law", "nope"], "no such law"),
    ("no-law", ["servo", "tetrahedron-table1"], "no law; give --law"),
    ("unknown-robot", ["servo", "table1-ibvs", "--robot", "nope"], "nope"),
    ("unknown-source", ["servo", "table1-ibvs", "--source", "camera"], "no such feature source"),
    ("unknown-noise", ["servo", "table1-ibvs", "--source", "noise:pink"], "no such model"),
    ("law-needs-planar", ["servo", "tetrahedron-table1", "--law", "hybrid"],
     "needs a planar target"),
    ("law-needs-points", ["servo", "leaf-clutter-shadows", "--law", "ibvs"],
     "needs point features"),
    ("moments-on-dots", ["servo", "tetrahedron-table1", "--law", "moments"],
     "needs a planar target"),
    ("disparity-without-rig", ["servo", "tetrahedron-table1", "--law", "disparity"],
     "needs a stereo rig"),
    ("no-such-pattern", ["servo", "tableX-*"], "matches none"),
    ("out-of-reach", ["servo", "table2-ibvs", "--set", "initial.t_m=[0.0, 0.0, -5.0]"],
     "out of reach"),
    ("unknown-key", ["servo", "table1-ibvs", "--set", "control.gian=0.3"], "unknown key"),
    ("bad-gain", ["servo", "table1-ibvs", "--gain", "-1"], "control.gain"),
    ("nan-gain", ["servo", "table1-ibvs", "--set", "control.gain=nan"], "control.gain"),
    ("bad-interaction-type", ["servo", "table1-ibvs", "--set", "control.dt_s='fast'"],
     "control.dt_s"),
    ("unknown-scenario", ["servo", "no-such-thing", "--law", "ibvs"], "no-such-thing"),
    ("unknown-tracker", ["servo", "book-hybrid", "--source", "rendered:nosuch"],
     "rendered:nosuch: no such tracker; known: seed"),
    ("contour-tracker-on-dots", ["servo", "table1-ibvs", "--source", "rendered:klt"],
     "a set of dots, which a contour tracker cannot follow"),
    ("dot-tracker-on-contour", ["servo", "book-hybrid", "--source", "rendered:dots"],
     "has no dots"),
    ("empty-tracker", ["servo", "book-hybrid", "--source", "rendered:"],
     "expected rendered or rendered:TRACKER"),
    ("bad-on-lost", ["servo", "book-hybrid", "--set", "control.on_lost='wait'"],
     "control.on_lost"),
]


@pytest.mark.parametrize("argv, message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_servo_input_is_one_line_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "runs"
    assert main([*argv, "--out", str(out)]) == 2
    err = _err(capsys)
    assert err.count("\n") == 1 and err.startswith("vsreplay: error: "), err
    assert message in err, err
    assert not out.exists()  # nothing written


def test_a_urdf_that_does_not_parse(tmp_path, capsys):
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    assert main(["servo", "table1-ibvs", "--robot", str(bad), "--out",
                 str(tmp_path / "o")]) == 2
    err = _err(capsys)
    assert str(bad) in err and err.count("\n") == 1


def test_servo_list_names_laws_robots_sources_models_and_scenarios(capsys):
    assert main(["servo", "list"]) == 0
    out = capsys.readouterr().out
    for word in ("ibvs", "hybrid", "2half-d", "gantry", "arm", "truth", "cervera", "gaussian",
                 "table1-ibvs", "book-hybrid"):
        assert word in out, word


def test_a_servo_run_folder_holds_what_the_run_did(tmp_path, capsys):
    out = tmp_path / "runs"
    assert main(["servo", "table1-ibvs", "--out", str(out), "--steps", "40"]) == 0
    run = json.loads((out / "table1-ibvs" / "run.json").read_text())
    steps = pd.read_parquet(out / "table1-ibvs" / "steps.parquet")
    assert run["kind"] == "servo" and run["stop_reason"] == "step_cap"
    assert run["summary"]["steps"] == {"value": 40, "unit": "steps"}
    assert len(steps) == 41 and list(steps["step"]) == list(range(41))
    assert steps["event"].iloc[-1] == "step_cap"
    # the recorded pose at step 0 is the spec's initial pose (Table 1: (0, 0, -0.5) m)
    np.testing.assert_allclose(steps[["cam2world_03", "cam2world_13", "cam2world_23"]]
                               .iloc[0], [0.0, 0.0, -0.5], atol=1e-12)
    # error_norm is the norm of the recorded error columns
    e = steps[[c for c in steps.columns if c.startswith("e") and c[1:].isdigit()]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), steps["error_norm"], rtol=1e-12)
    # a second run refuses to replace it without --force, and replaces it with it
    assert main(["servo", "table1-ibvs", "--out", str(out), "--steps", "40"]) == 2
    assert "already exists" in _err(capsys)
    assert main(["servo", "table1-ibvs", "--out", str(out), "--steps", "5", "--force"]) == 0
    assert len(pd.read_parquet(out / "table1-ibvs" / "steps.parquet")) == 6
    assert sorted(os.listdir(out)) == ["table1-ibvs"]


def test_servo_runs_in_the_report_and_the_gate(tmp_path, capsys):
    out = tmp_path / "runs"
    assert main(["servo", "table1-ibvs", "book-hybrid", "--out", str(out)]) == 0
    html = tmp_path / "r.html"
    assert main(["report", str(out), "--out", str(html)]) == 0
    text = html.read_text()
    assert "table1-ibvs" in text and "book-hybrid" in text and "camera screw" in text
    cfg = tmp_path / "gate.toml"
    cfg.write_text("[metrics.final_position_error_mm]\nmax = 1.0\n"
                   "[metrics.converged]\nmin = 1\n")
    assert main(["gate", str(out), "--config", str(cfg)]) == 0
    cfg.write_text("[metrics.min_border_margin_px]\nmin = 1000.0\n")
    assert main(["gate", str(out), "--config", str(cfg)]) == 1


def test_a_noise_source_run_writes_its_folder(tmp_path, capsys):
    # regression: run.json's error_model took the noise model for a replay error model
    out = tmp_path / "runs"
    assert main(["servo", "table1-ibvs", "--source", "noise:cervera", "--steps", "20",
                 "--out", str(out)]) == 0
    run = json.loads((out / "table1-ibvs" / "run.json").read_text())
    assert run["source"] == "noise:cervera" and run["error_model"] is None
    steps = pd.read_parquet(out / "table1-ibvs" / "steps.parquet")
    s = steps[[c for c in steps.columns if c[:1] == "s" and c[1:].isdigit()]].to_numpy()
    s_true = steps[[c for c in steps.columns if c.startswith("s_true")]].to_numpy()
    assert s.shape == s_true.shape and np.any(s != s_true)  # the noise, beside the truth
