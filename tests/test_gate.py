"""The regression gate: thresholds from TOML, pass/fail, baselines, Markdown and JUnit.

Run folders are written by hand with chosen summary values (run.json and a one-row
frames.parquet), so every verdict is checked against arithmetic done here; one test
gates a run scored on a tiny generated dataset (marked ``render``).
"""

import json
import xml.etree.ElementTree as ET

import pandas as pd
import pytest
from helpers import make_dataset

from vsreplay.cli import main
from vsreplay.errors import InputError
from vsreplay.replay import metrics
from vsreplay.reports.gate import GateResult, load_gate_config, run_gate
from vsreplay.reports.gate_output import format_text, write_junit, write_markdown

CONFIG = """
[metrics.contour_error_mean_px]
max = 0.5            # absolute threshold
[metrics.failures_per_100_frames]
max = 0.0
[metrics."precision_at_2px"]
min = 0.99
"""

RELATIVE = """
[metrics.time_median_ms]
max_relative = 1.5
[metrics.fps]
min_relative = 0.8
"""


def _run(path, tracker="seed", scenario="book-clean", **values):
    """A run folder whose summary holds ``values`` (with their units)."""
    path.mkdir(parents=True)
    run = {"metric_spec_version": metrics.METRIC_SPEC_VERSION,
           "tracker": {"name": tracker, "config": {}},
           "dataset": {"path": "/nowhere", "scenario": scenario, "seed": 1, "frames": 1,
                       "fps": 25.0},
           "summary": {k: {"value": v, "unit": metrics.UNITS[k]} for k, v in values.items()}}
    (path / "run.json").write_text(json.dumps(run))
    pd.DataFrame({"frame": [0], "event": ["init"], "failure": [False]}).to_parquet(
        path / "frames.parquet")
    return path


def _config(tmp_path, text, name="gate.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = {"contour_error_mean_px": 0.31, "failures_per_100_frames": 0.0,
        "precision_at_2px": 0.995}


# --------------------------------------------------------------------------- verdicts


def test_all_checks_pass(tmp_path):
    run = _run(tmp_path / "run", **GOOD)
    result = run_gate(run, load_gate_config(_config(tmp_path, CONFIG)))
    assert isinstance(result, GateResult)
    assert result.passed and result.exit_code == 0 and result.failed == ()
    got = [(c.metric, c.kind, c.value, c.unit, c.threshold, c.passed) for c in result.checks]
    assert got == [
        ("contour_error_mean_px", "max", 0.31, "px", 0.5, True),
        ("failures_per_100_frames", "max", 0.0, "per 100 frames", 0.0, True),
        ("precision_at_2px", "min", 0.995, "fraction of scored frames", 0.99, True)]
    assert result.checks[0].message == "contour_error_mean_px = 0.31 px ≤ 0.5 px (max)"
    assert all(c.run == str(run) and c.tracker == "seed" and c.dataset == "book-clean"
               for c in result.checks)


def test_a_check_over_its_max_or_under_its_min_fails(tmp_path):
    run = _run(tmp_path / "run", contour_error_mean_px=0.5000001,
               failures_per_100_frames=1.25, precision_at_2px=0.99)
    result = run_gate(run, _config(tmp_path, CONFIG))  # a path works as the config
    assert not result.passed and result.exit_code == 1
    assert [c.passed for c in result.checks] == [False, False, True]  # min is inclusive
    assert result.failed == result.checks[:2]
    assert result.checks[0].message == \
        "contour_error_mean_px = 0.5000001 px > 0.5 px (max)"  # digits tell them apart
    assert result.checks[1].message == \
        "failures_per_100_frames = 1.25 > 0 per 100 frames (max)"
    text = format_text(result)
    assert text.splitlines()[-1] == "gate FAILED: 1 of 3 checks passed, 2 failed"
    assert text.splitlines()[0] == f"gate: 1 run: {run}"
    assert text.splitlines()[1].startswith("FAIL  seed on book-clean (")


def test_a_value_of_none_or_missing_fails(tmp_path):
    run = _run(tmp_path / "run", contour_error_mean_px=None, failures_per_100_frames=0.0)
    result = run_gate(run, _config(tmp_path, CONFIG))
    assert [c.passed for c in result.checks] == [False, True, False]
    none, _, missing = result.checks
    assert none.value is None and none.threshold == 0.5
    assert none.message == ("contour_error_mean_px is None (not computable on this run); "
                            "required ≤ 0.5 px (max)")
    assert missing.message.startswith("precision_at_2px is missing from the run's summary")
    assert result.exit_code == 1


def test_not_computable_is_its_own_mark_and_configurable(tmp_path):
    run = _run(tmp_path / "run", contour_error_mean_px=None, failures_per_100_frames=0.0,
               precision_at_2px=1.0)
    strict = run_gate(run, _config(tmp_path, CONFIG))
    assert [c.mark for c in strict.checks] == ["N/A", "PASS", "PASS"] and not strict.passed
    assert "(not computable: counted as a failure)" in format_text(strict)
    lenient = run_gate(run, _config(tmp_path, '[gate]\nnot_computable = "pass"\n' + CONFIG))
    assert [c.mark for c in lenient.checks] == ["N/A", "PASS", "PASS"] and lenient.passed
    assert "(not computable: counted as a pass)" in format_text(lenient)
    assert lenient.exit_code == 0 and strict.exit_code == 1


def test_several_runs_each_checked(tmp_path):
    good = _run(tmp_path / "good", tracker="ecc", **GOOD)
    bad = _run(tmp_path / "bad", tracker="klt", scenario="occlusion-sweep",
               **dict(GOOD, precision_at_2px=0.5))
    result = run_gate([good, bad], _config(tmp_path, CONFIG))
    assert len(result.checks) == 6
    assert [(c.tracker, c.metric, c.passed) for c in result.checks] == [
        ("ecc", "contour_error_mean_px", True), ("ecc", "failures_per_100_frames", True),
        ("ecc", "precision_at_2px", True), ("klt", "contour_error_mean_px", True),
        ("klt", "failures_per_100_frames", True), ("klt", "precision_at_2px", False)]
    assert result.runs == (str(good), str(bad))
    assert not result.passed


# --------------------------------------------------------------------------- baselines


def test_relative_thresholds_against_a_baseline(tmp_path):
    cfg = _config(tmp_path, RELATIVE)
    base = _run(tmp_path / "base", time_median_ms=4.0, fps=250.0)
    ok = _run(tmp_path / "ok", time_median_ms=5.9, fps=200.0)  # 5.9 <= 6.0, 200 >= 200
    slow = _run(tmp_path / "slow", time_median_ms=6.1, fps=160.0)
    r_ok = run_gate(ok, cfg, base)
    assert r_ok.passed
    assert [c.threshold for c in r_ok.checks] == [pytest.approx(6.0), pytest.approx(200.0)]
    assert [c.baseline_value for c in r_ok.checks] == [4.0, 250.0]
    assert r_ok.checks[0].message == \
        "time_median_ms = 5.9 ms ≤ 6 ms (1.5 x baseline 4)"
    r_slow = run_gate(slow, cfg, base)
    assert [c.passed for c in r_slow.checks] == [False, False]
    assert r_slow.checks[1].message == \
        "fps = 160 frames/s < 200 frames/s (0.8 x baseline 250)"


def test_one_baseline_per_run(tmp_path):
    cfg = _config(tmp_path, RELATIVE)
    runs = [_run(tmp_path / "a", time_median_ms=3.0, fps=100.0),
            _run(tmp_path / "b", time_median_ms=3.0, fps=100.0)]
    bases = [_run(tmp_path / "base-a", time_median_ms=2.0, fps=100.0),  # 3 <= 3: pass
             _run(tmp_path / "base-b", time_median_ms=1.0, fps=100.0)]  # 3 > 1.5: fail
    result = run_gate(runs, cfg, bases)
    assert [c.passed for c in result.checks] == [True, True, False, True]
    assert [c.baseline for c in result.checks] == [str(bases[0])] * 2 + [str(bases[1])] * 2
    with pytest.raises(InputError, match=r"expected one baseline run folder or one per run "
                                         r"\(2\), found 3"):
        run_gate(runs, cfg, [*bases, bases[0]])


def test_relative_without_baseline_is_bad_input(tmp_path):
    cfg = _config(tmp_path, RELATIVE)
    run = _run(tmp_path / "run", time_median_ms=3.0, fps=100.0)
    with pytest.raises(InputError) as e:
        run_gate(run, cfg)
    assert str(e.value) == (f"{cfg}: field 'metrics.time_median_ms.max_relative' is relative "
                            f"to a baseline run; expected --baseline RUN_DIR, found none")


def test_baseline_without_the_value_fails_the_check(tmp_path):
    run = _run(tmp_path / "run", time_median_ms=3.0, fps=100.0)
    base = _run(tmp_path / "base", time_median_ms=None, fps=100.0)
    result = run_gate(run, _config(tmp_path, RELATIVE), base)
    assert [c.passed for c in result.checks] == [False, True]
    assert result.checks[0].threshold is None
    assert result.checks[0].message == (
        f"time_median_ms: the baseline {base} has no value (None (not computable on this "
        f"run)); max_relative 1.5 needs one")


def test_not_a_run_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="empty: not a vsreplay run folder"):
        run_gate(tmp_path / "empty", _config(tmp_path, CONFIG))
    run = _run(tmp_path / "run", **GOOD)
    data = json.loads((run / "run.json").read_text())
    data["summary"]["precision_at_2px"]["value"] = "high"
    (run / "run.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"run\.json: field 'summary\.precision_at_2px\.value': "
                                         r"expected a number or null, found a string 'high'"):
        run_gate(run, _config(tmp_path, CONFIG))


# --------------------------------------------------------------------------- outputs


def test_junit_counts_and_escaping(tmp_path):
    evil = '<b>"klt" & co</b>\x01'
    runs = [_run(tmp_path / "a", tracker="ecc", **GOOD),
            _run(tmp_path / "b", tracker=evil, **dict(GOOD, contour_error_mean_px=0.9,
                                                       precision_at_2px=None))]
    result = run_gate(runs, _config(tmp_path, CONFIG))
    out = write_junit(result, tmp_path / "out" / "junit.xml")
    root = ET.parse(out).getroot()
    assert root.tag == "testsuites"
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("6", "2", "0")
    suites = root.findall("testsuite")
    assert [(s.get("tests"), s.get("failures")) for s in suites] == [("3", "0"), ("3", "2")]
    cases = root.iter("testcase")
    assert len(list(root.iter("testcase"))) == 6
    assert [c.get("name") for c in cases][:3] == [
        "contour_error_mean_px max 0.5", "failures_per_100_frames max 0",
        "precision_at_2px min 0.99"]
    failures = list(root.iter("failure"))
    assert [f.get("message") for f in failures] == [c.message for c in result.failed]
    assert failures[0].get("message") == "contour_error_mean_px = 0.9 px > 0.5 px (max)"
    bad_cases = suites[1].findall("testcase")
    # the name survives the round trip; the control character (not XML) is replaced
    assert bad_cases[0].get("classname") == \
        'vsreplay.gate.<b>"klt" & co</b>\ufffd.book-clean'
    assert suites[1].find("properties/property[@name='run']").get("value") == str(runs[1])


def test_markdown_table(tmp_path):
    runs = [_run(tmp_path / "a", tracker="a|b", **GOOD),
            _run(tmp_path / "b", tracker="<i>x</i>", **dict(GOOD, failures_per_100_frames=2))]
    result = run_gate(runs, _config(tmp_path, CONFIG))
    text = write_markdown(result, tmp_path / "gate.md").read_text()
    lines = text.splitlines()
    assert lines[0] == "# Gate FAILED"
    assert "5 of 6 checks passed, **1 failed**." in lines
    rows = [ln for ln in lines if ln.startswith(("| pass", "| **FAIL**"))]
    assert len(rows) == 6
    assert sum(r.startswith("| **FAIL**") for r in rows) == 1
    header = next(ln for ln in lines if ln.startswith("| result"))
    # a pipe in a name is escaped: every row has the header's number of cells
    n = header.count("|")
    assert all(r.replace("\\|", "").count("|") == n for r in rows)
    assert "a\\|b" in rows[0]
    assert "<i>" not in text and "\\<i\\>x\\</i\\>" in text
    fail = next(r for r in rows if r.startswith("| **FAIL**"))
    assert "`failures_per_100_frames`" in fail and "| 2 |" in fail


def test_passing_markdown(tmp_path):
    result = run_gate(_run(tmp_path / "a", **GOOD), _config(tmp_path, CONFIG))
    text = write_markdown(result, tmp_path / "gate.md").read_text()
    assert text.splitlines()[:3] == ["# Gate PASSED", "", "3 of 3 checks passed."]


# --------------------------------------------------------------------------- config errors


@pytest.mark.parametrize("text, message", [
    ("[metrics.contour_err_mean_px]\nmax = 1\n",
     "field 'metrics.contour_err_mean_px': unknown metric 'contour_err_mean_px'; did you "
     "mean 'contour_error_mean_px'?"),
    ("[metrics.fps]\nmaximum = 3\n",
     "field 'metrics.fps.maximum': unknown key 'maximum'; expected one of max, min, "
     "max_relative, min_relative"),
    ('[metrics.fps]\nmin = "30"\n',
     "field 'metrics.fps.min': expected a finite number, found a string '30'"),
    ("[metrics.fps]\nmin = true\n",
     "field 'metrics.fps.min': expected a finite number, found a boolean True"),
    ("[metrics.fps]\nmin = nan\n",
     "field 'metrics.fps.min': expected a finite number, found a number nan"),
    ("[metrics.fps]\nmin = [1]\n",
     "field 'metrics.fps.min': expected a finite number, found an array [1]"),
    ("[metrics.fps]\nmin_relative = -1\n",
     "field 'metrics.fps.min_relative': expected a factor >= 0"),
    ("[metrics.fps]\nmin = 50\nmax = 10\n",
     "field 'metrics.fps': min 50 is above max 10; no value can pass"),
    ("[metrics.fps]\n", "field 'metrics.fps': expected at least one of max, min"),
    ("[metrics]\nfps = 3\n", "field 'metrics.fps': expected a table of thresholds"),
    ("metrics = 3\n", "field 'metrics': expected a table, found an integer"),
    ("[metrics]\n", "field 'metrics': expected at least one [metrics.NAME] table"),
    ("", "field 'metrics' missing"),
    ("[gate]\nname = 'x'\n[metrics.fps]\nmin = 1\n",
     "field 'gate': expected a table with only 'not_computable'"),
    ("[gate]\nnot_computable = 'skip'\n[metrics.fps]\nmin = 1\n",
     "field 'gate.not_computable': expected \"fail\" or \"pass\", found 'skip'"),
    ("[gates]\n[metrics.fps]\nmin = 1\n", "unknown top-level field 'gates'"),
    ("[metrics.fps\nmin = 1\n", "not valid TOML"),
    ('[metrics."a.b"]\nmax = 1\n', "field 'metrics.\"a.b\"': unknown metric 'a.b'"),
])
def test_bad_config(tmp_path, text, message):
    p = _config(tmp_path, text)
    with pytest.raises(InputError) as e:
        load_gate_config(p)
    assert str(e.value).startswith(f"{p}: ")
    assert message in str(e.value)


def test_unreadable_config(tmp_path):
    with pytest.raises(InputError, match=r"missing\.toml: cannot read the gate configuration"):
        load_gate_config(tmp_path / "missing.toml")
    p = tmp_path / "latin1.toml"
    p.write_bytes(b"# caf\xe9\n")
    with pytest.raises(InputError,
                       match=r"latin1.toml: expected UTF-8 text, found undecodable bytes at byte"):
        load_gate_config(p)


def test_config_keeps_file_order(tmp_path):
    cfg = load_gate_config(_config(tmp_path, CONFIG + RELATIVE))
    assert [(t.metric, t.kind, t.limit) for t in cfg.thresholds] == [
        ("contour_error_mean_px", "max", 0.5), ("failures_per_100_frames", "max", 0.0),
        ("precision_at_2px", "min", 0.99), ("time_median_ms", "max_relative", 1.5),
        ("fps", "min_relative", 0.8)]
    assert cfg.needs_baseline


# --------------------------------------------------------------------------- a scored run


@pytest.mark.render
def test_gate_on_a_scored_run(tmp_path):
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.scoring import score_dataset

    ds = open_dataset(make_dataset(tmp_path, "book-clean", [
        "frames=8", "camera.width=320", "camera.height=240", "camera.fx=300.0",
        "camera.fy=300.0"]))
    run = tmp_path / "run"
    summary = score_dataset(ds, "ecc", run)["summary"]
    err = summary["contour_error_mean_px"]["value"]
    cfg = _config(tmp_path, f"[metrics.contour_error_mean_px]\nmax = {err!r}\n"
                            f"[metrics.time_median_ms]\nmax_relative = 1.0\n")
    result = run_gate(run, cfg, baseline_dir=run)  # itself as baseline: equal passes
    assert result.passed
    assert [c.value for c in result.checks] == [err, summary["time_median_ms"]["value"]]
    tight = _config(tmp_path, f"[metrics.contour_error_mean_px]\nmax = {err * 0.5!r}\n",
                    name="tight.toml")
    assert run_gate(run, tight).exit_code == 1


def test_the_example_gate_in_docs_works_as_its_first_line_says(tmp_path, capsys):
    from pathlib import Path

    example = Path(__file__).parents[1] / "docs" / "gate.example.toml"
    cfg = load_gate_config(example)
    assert cfg.not_computable == "fail"
    assert [t.metric for t in cfg.thresholds] == [
        "contour_error_mean_px", "failures_per_100_frames", "precision_at_2px"]
    # `vsreplay gate RUNS --config docs/gate.example.toml`, without a baseline: a verdict
    good = _run(tmp_path / "good", contour_error_mean_px=0.2, failures_per_100_frames=0.0,
                precision_at_2px=1.0)
    bad = _run(tmp_path / "bad", contour_error_mean_px=0.7, failures_per_100_frames=0.0,
               precision_at_2px=1.0)
    assert main(["gate", str(good), "--config", str(example)]) == 0
    assert main(["gate", str(bad), "--config", str(example)]) == 1
    capsys.readouterr()
