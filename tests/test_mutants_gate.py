"""Mutation tests of the gate's verdicts (vsreplay/reports/gate.py; docs/mutation-testing.md):
a run's summary values and units, and the checks of a sweep folder, each check's every
field against the arithmetic done here."""

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vsreplay.errors import InputError
from vsreplay.reports import gate as G
from vsreplay.sweeps import run as sweep_run

RUN = Path("/runs/r1")


# --------------------------------------------------------------------------- summary values


def test_summary_value_and_unit():
    run = {"summary": {"contour_error_mean_px": {"value": 0.25, "unit": "mm"},
                       "fps": {"value": 30}, "precision_at_2px": {"value": None, "unit": ""},
                       "time_median_ms": {"value": float("inf"), "unit": "ms"}}}
    # the run's own unit wins; without one, the metric's unit
    assert G._summary_value(run, RUN, "contour_error_mean_px") == (0.25, "mm", None)
    assert G._summary_value(run, RUN, "fps") == (30.0, "frames/s", None)
    assert G._summary_value(run, RUN, "precision_at_2px") == (
        None, "fraction of scored frames", "None (not computable on this run)")
    assert G._summary_value(run, RUN, "time_median_ms") == (
        None, "ms", "inf (not a finite number)")
    assert G._summary_value(run, RUN, "failures") == (
        None, "count", "missing from the run's summary")
    assert G._summary_value(run, RUN, "no_such_metric") == (
        None, "", "missing from the run's summary")
    # a metric the gate does not know, without a unit of its own: no unit at all
    own = {"summary": {"my_metric": {"value": 2.0}, "my_other": {"value": 1, "unit": None}}}
    assert G._summary_value(own, RUN, "my_metric") == (2.0, "", None)
    assert G._summary_value(own, RUN, "my_other") == (1.0, "", None)


@pytest.mark.parametrize(("summary", "message"), [
    ([1, 2], "/runs/r1/run.json: field 'summary': expected an object, found an array"),
    ({"fps": 3.0}, "/runs/r1/run.json: field 'summary.fps': expected an object with 'value' "
                   "and 'unit', found 3.0"),
    ({"fps": {"unit": "frames/s"}}, "/runs/r1/run.json: field 'summary.fps': expected an "
                                    "object with 'value' and 'unit', found {'unit': "
                                    "'frames/s'}"),
    ({"fps": {"value": "30"}}, "/runs/r1/run.json: field 'summary.fps.value': expected a "
                               "number or null, found a string '30'"),
])
def test_bad_summaries_are_named(summary, message):
    with pytest.raises(InputError, match="^" + re.escape(message) + "$"):
        G._summary_value({"summary": summary}, RUN, "fps")


# --------------------------------------------------------------------------- sweep checks


def _sweep(monkeypatch, statistics, res, trackers=("seed", "ecc"), doc=None):
    """Sweep folders under /sweeps that read as ``doc`` (default: a sweep named
    occlusion-sweep of ``trackers`` with those statistics) and the results ``res``."""
    if doc is None:
        doc = {"name": "occlusion-sweep", "spec": {"trackers": list(trackers)},
               "statistics": statistics}

    def read_sweep(path):
        assert str(path).startswith("/sweeps/"), path
        return doc, res

    monkeypatch.setattr(sweep_run, "read_sweep", read_sweep)
    monkeypatch.setattr(sweep_run, "is_sweep", lambda path: True)


def _results():
    # contour error: seed is ecc + 0.5 px on every sequence; precision: seed 0.25 lower
    rows = []
    for k in range(4):
        rows.append({"sequence": f"s{k}", "tracker": "ecc", "contour_error_mean_px": 1.0 + k,
                     "precision_at_2px": 0.75})
        rows.append({"sequence": f"s{k}", "tracker": "seed", "contour_error_mean_px": 1.5 + k,
                     "precision_at_2px": 0.5})
    return pd.DataFrame(rows)


STATS = {"metrics": [
    {"tracker": "seed", "metric": "contour_error_mean_px", "mean": 3.0, "low": 2.0,
     "high": 4.0},
    {"tracker": "ecc", "metric": "contour_error_mean_px", "mean": 2.5, "low": None,
     "high": 3.5},
]}


def _config(sweep, metrics=None, not_computable="fail"):
    data = {"sweep": sweep, "gate": {"not_computable": not_computable}}
    if metrics:
        data["metrics"] = metrics
    return G.parse_gate_config(data, Path("gate.toml"))


def _fields(c):
    return (c.metric, c.kind, c.limit, c.threshold, c.value, c.unit, c.passed, c.message,
            c.run, c.tracker, c.dataset, c.computable)


def test_sweep_thresholds_on_the_statistics_over_sequences(monkeypatch):
    _sweep(monkeypatch, STATS, _results())
    config = _config({"metrics": {"contour_error_mean_px": {
        "max_mean": 3.0, "max_upper": 3.9, "min_lower": 2.0, "min_mean": 2.6}}})
    result = G.run_gate("/sweeps/occ", config)
    got = [_fields(c) for c in result.checks]
    m, px, run, name = "contour_error_mean_px", "px", "/sweeps/occ", "occlusion-sweep"
    assert got == [
        (m, "max_mean", 3.0, 3.0, 3.0, px, True,
         f"{m} mean over sequences = 3 ≤ 3 (max_mean)", run, "seed", name, True),
        (m, "max_upper", 3.9, 3.9, 4.0, px, False,
         f"{m} upper 95 % bound over sequences = 4 > 3.9 (max_upper)", run, "seed", name,
         True),
        (m, "min_lower", 2.0, 2.0, 2.0, px, True,
         f"{m} lower 95 % bound over sequences = 2 ≥ 2 (min_lower)", run, "seed", name, True),
        (m, "min_mean", 2.6, 2.6, 3.0, px, True,
         f"{m} mean over sequences = 3 ≥ 2.6 (min_mean)", run, "seed", name, True),
        (m, "max_mean", 3.0, 3.0, 2.5, px, True,
         f"{m} mean over sequences = 2.5 ≤ 3 (max_mean)", run, "ecc", name, True),
        (m, "max_upper", 3.9, 3.9, 3.5, px, True,
         f"{m} upper 95 % bound over sequences = 3.5 ≤ 3.9 (max_upper)", run, "ecc", name,
         True),
        (m, "min_lower", 2.0, 2.0, None, px, False,
         f"{m} lower 95 % bound not computable (no scored sequence, or fewer than 2)", run,
         "ecc", name, False),
        (m, "min_mean", 2.6, 2.6, 2.5, px, False,
         f"{m} mean over sequences = 2.5 < 2.6 (min_mean)", run, "ecc", name, True),
    ]
    assert not result.passed
    # only the trackers asked for, and "pass" for what cannot be computed when so configured
    config = _config({"trackers": ["ecc"], "metrics": {"contour_error_mean_px": {
        "min_lower": 2.0}}}, not_computable="pass")
    (c,) = G.run_gate("/sweeps/occ", config).checks
    assert (c.tracker, c.passed, c.computable) == ("ecc", True, False)
    # no statistics at all (no unit of the sweep scored): not computable
    _sweep(monkeypatch, None, _results())
    (c,) = G.run_gate("/sweeps/occ", _config({"metrics": {"precision_at_2px": {
        "min_mean": 0.5}}, "trackers": ["seed"]})).checks
    assert (c.value, c.passed, c.computable) == (None, False, False)


def test_sweep_not_worse_by_hand(monkeypatch):
    """A constant paired difference has its own value as the one-sided bound: seed - ecc
    = 0.5 px (lower is better) and -0.25 (precision, higher is better)."""
    _sweep(monkeypatch, STATS, _results())
    config = _config({"not_worse": [
        {"a": "seed", "b": "ecc", "metric": "contour_error_mean_px", "margin": 0.5},
        {"a": "seed", "b": "ecc", "metric": "contour_error_mean_px", "margin": 0.25},
        {"a": "seed", "b": "ecc", "metric": "precision_at_2px", "margin": 0.25},
        {"a": "seed", "b": "ecc", "metric": "precision_at_2px", "margin": 0.125},
        {"a": "seed", "b": "ecc", "metric": "corner_rms_mean_px", "margin": 1.0}]})
    got = [_fields(c) for c in G.run_gate("/sweeps/occ", config).checks]
    m, p, run, name = "contour_error_mean_px", "precision_at_2px", "/sweeps/occ", \
        "occlusion-sweep"
    up = "upper one-sided 0.95 bound of mean(a - b) <= "
    lo = "lower one-sided 0.95 bound of mean(a - b) >= -"
    assert got == [
        (m, "not_worse", 0.5, 0.5, 0.5, "px", True,
         f"seed not worse than ecc on {m} by more than 0.5: {up}0.5; bound 0.5 over 4 paired "
         "sequences", run, "seed vs ecc", name, True),
        (m, "not_worse", 0.25, 0.25, 0.5, "px", False,
         f"seed not worse than ecc on {m} by more than 0.25: {up}0.25; bound 0.5 over 4 "
         "paired sequences", run, "seed vs ecc", name, True),
        (p, "not_worse", 0.25, 0.25, -0.25, "fraction of scored frames", True,
         f"seed not worse than ecc on {p} by more than 0.25: {lo}0.25; bound -0.25 over 4 "
         "paired sequences", run, "seed vs ecc", name, True),
        (p, "not_worse", 0.125, 0.125, -0.25, "fraction of scored frames", False,
         f"seed not worse than ecc on {p} by more than 0.125: {lo}0.125; bound -0.25 over 4 "
         "paired sequences", run, "seed vs ecc", name, True),
        ("corner_rms_mean_px", "not_worse", 1.0, 1.0, None, "px", False,
         "seed not worse than ecc on corner_rms_mean_px by more than 1: upper one-sided "
         "0.95 bound of mean(a - b) <= 1; bound none over 0 paired sequences", run,
         "seed vs ecc", name, False),
    ]


def test_sweep_gates_name_what_is_wrong(monkeypatch):
    _sweep(monkeypatch, STATS, _results())
    nw = {"a": "seed", "b": "klt", "metric": "contour_error_mean_px", "margin": 0.5}
    with pytest.raises(InputError, match="^" + re.escape(
            "gate.toml: field 'sweep.not_worse': 'klt' is not a tracker of the sweep "
            "/sweeps/occ (seed, ecc)") + "$"):
        G.run_gate("/sweeps/occ", _config({"not_worse": [nw]}))
    with pytest.raises(InputError, match="^" + re.escape(
            "gate.toml: field 'sweep.trackers': 'klt' is not a tracker of the sweep "
            "/sweeps/occ (seed, ecc)") + "$"):
        G.run_gate("/sweeps/occ", _config({"trackers": ["seed", "klt"], "metrics": {
            "precision_at_2px": {"min_mean": 0.5}}}))
    plain = G.parse_gate_config({"metrics": {"fps": {"min": 1.0}}}, Path("gate.toml"))
    with pytest.raises(InputError, match="^" + re.escape(
            "gate.toml: no [sweep] part for the sweep folder /sweeps/occ") + "$"):
        G.run_gate("/sweeps/occ", plain)


# --------------------------------------------------------------------------- run folders


def _run(path, tracker="seed", scenario="book-clean", **values):
    """A tracking run folder whose summary holds ``values`` (with their units)."""
    import json

    from vsreplay.replay import metrics

    path.mkdir(parents=True)
    run = {"metric_spec_version": metrics.METRIC_SPEC_VERSION,
           "tracker": {"name": tracker, "config": {}},
           "dataset": {"path": "/nowhere", "scenario": scenario, "seed": 1, "frames": 1,
                       "fps": 25.0},
           "summary": {k: {"value": v, "unit": metrics.UNITS.get(k, "")}
                       for k, v in values.items()}}
    (path / "run.json").write_text(json.dumps(run))
    pd.DataFrame({"frame": [0], "event": ["init"], "failure": [False]}).to_parquet(
        path / "frames.parquet")
    return path


def test_a_boolean_is_a_number_only_for_a_yes_no_metric(tmp_path):
    th = G.Threshold("converged", "min", 1.0)
    c = G._check(th, {"summary": {"converged": {"value": True, "unit": "bool"}},
                      "kind": "servo", "law": {"name": "ibvs"}, "name": "t1"}, RUN, None)
    assert (c.value, c.passed, c.tracker, c.dataset) == (1.0, True, "ibvs", "t1")
    run = {"summary": {"precision_at_2px": {"value": True, "unit": ""}}}
    message = ("/runs/r1/run.json: field 'summary.precision_at_2px.value': expected a number "
               "or null, found a boolean True")
    with pytest.raises(InputError, match="^" + re.escape(message) + "$"):
        G._check(G.Threshold("precision_at_2px", "min", 0.5), run, RUN, None)
    base = ({"summary": {"fps": {"value": "x"}}}, "/runs/base")
    with pytest.raises(InputError, match="^" + re.escape(
            "/runs/base/run.json: field 'summary.fps.value': expected a number or null, "
            "found a string 'x'") + "$"):
        G._check(G.Threshold("fps", "min_relative", 0.5), {"summary": {"fps": {
            "value": 3.0}}}, RUN, base)


def test_a_relative_check_without_a_baseline_value(tmp_path):
    run = _run(tmp_path / "run", fps=30.0)
    base = _run(tmp_path / "base", fps=None)
    config = G.parse_gate_config({"metrics": {"fps": {"min_relative": 0.8}}},
                                 tmp_path / "gate.toml")
    result = G.run_gate(run, config, base)
    (c,) = result.checks
    assert (c.value, c.threshold, c.passed, c.baseline_value) == (30.0, None, False, None)
    assert c.computable is False and c.baseline == str(base)
    assert result.config == tmp_path / "gate.toml"


def test_not_computable_checks_are_flagged(tmp_path):
    run = _run(tmp_path / "run", fps=None)
    (c,) = G.run_gate(run, G.parse_gate_config({"metrics": {"fps": {"min": 1.0}}})).checks
    assert c.computable is False and c.passed is False and c.value is None


def test_baselines_of_other_runs_and_their_count(tmp_path):
    runs = [_run(tmp_path / f"r{k}", fps=30.0 + k) for k in range(3)]
    base = _run(tmp_path / "base", fps=30.0)
    other = _run(tmp_path / "other", tracker="ecc", fps=30.0)
    config = G.parse_gate_config({"metrics": {"fps": {"min_relative": 1.0}}},
                                 tmp_path / "gate.toml")
    # one baseline for three runs: each compared with it
    result = G.run_gate(runs, config, base)
    assert [(c.value, c.threshold, c.passed) for c in result.checks] == [
        (30.0, 30.0, True), (31.0, 30.0, True), (32.0, 30.0, True)]
    # one per run, in order
    result = G.run_gate(runs[:2], config, [runs[1], runs[0]])
    assert [(c.value, c.threshold) for c in result.checks] == [(30.0, 31.0), (31.0, 30.0)]
    with pytest.raises(InputError, match="^" + re.escape(
            "--baseline: expected one baseline run folder or one per run (2), found 3") + "$"):
        G.run_gate(runs[:2], config, runs)
    message = (f"--baseline {other}: is ecc/book-clean (tracker or law / dataset or task) but "
               f"the run {runs[0]} is seed/book-clean; give the baseline of the same tracker "
               f"and dataset, or --any-baseline to compare anyway")
    with pytest.raises(InputError, match="^" + re.escape(message) + "$"):
        G.run_gate(runs[0], config, other)
    (c,) = G.run_gate(runs[0], config, other, any_baseline=True).checks
    assert (c.threshold, c.passed) == (30.0, True)
    # without a path, the configuration is named as such
    unnamed = G.parse_gate_config({"metrics": {"fps": {"min_relative": 1.0}}})
    with pytest.raises(InputError, match="^" + re.escape(
            "gate configuration: field 'metrics.fps.min_relative' is relative to a baseline "
            "run; expected --baseline RUN_DIR, found none") + "$"):
        G.run_gate(runs[0], unnamed)
    with pytest.raises(InputError, match="^" + re.escape(
            "gate: no run folder given; expected one or more run folders") + "$"):
        G.run_gate([], config)


def test_run_and_sweep_folders_together(tmp_path, monkeypatch):
    run = _run(tmp_path / "run", fps=30.0)
    _sweep(monkeypatch, STATS, _results())
    monkeypatch.setattr(sweep_run, "is_sweep", lambda path: str(path).startswith("/sweeps"))
    config = G.parse_gate_config({"metrics": {"fps": {"min": 25.0}}, "sweep": {
        "trackers": ["seed"], "metrics": {"contour_error_mean_px": {"max_mean": 3.0}}}},
        tmp_path / "gate.toml")
    result = G.run_gate(["/sweeps/a", run, "/sweeps/b"], config)
    assert [(c.run, c.metric, c.value) for c in result.checks] == [
        ("/sweeps/a", "contour_error_mean_px", 3.0), (str(run), "fps", 30.0),
        ("/sweeps/b", "contour_error_mean_px", 3.0)]
    assert result.runs == ("/sweeps/a", str(run), "/sweeps/b")
    only_sweep = G.parse_gate_config({"sweep": {"metrics": {"contour_error_mean_px": {
        "max_mean": 3.0}}}}, tmp_path / "gate.toml")
    with pytest.raises(InputError, match="^" + re.escape(
            f"{tmp_path / 'gate.toml'}: no [metrics.NAME] thresholds for the run folder {run} "
            f"(only a [sweep] part)") + "$"):
        G.run_gate(run, only_sweep)
    unnamed = G.parse_gate_config({"sweep": {"metrics": {"contour_error_mean_px": {
        "max_mean": 3.0}}}})
    with pytest.raises(InputError, match="^" + re.escape(
            f"gate configuration: no [metrics.NAME] thresholds for the run folder {run} "
            f"(only a [sweep] part)") + "$"):
        G.run_gate(run, unnamed)


def test_a_sweep_document_without_a_name_or_trackers(monkeypatch):
    config = _config({"metrics": {"contour_error_mean_px": {"max_mean": 3.0}}})
    _sweep(monkeypatch, None, _results(), doc={"spec": {"trackers": ["seed"]},
                                                "statistics": STATS})
    (c,) = G.run_gate("/sweeps/occ", config).checks
    assert (c.dataset, c.tracker, c.value, c.passed) == ("?", "seed", 3.0, True)
    _sweep(monkeypatch, None, _results(), doc={"name": "n", "statistics": STATS})
    assert G.run_gate("/sweeps/occ", config).checks == ()  # no tracker: nothing to check
    _sweep(monkeypatch, None, _results(), doc={"name": "n", "spec": {}, "statistics": STATS})
    assert G.run_gate("/sweeps/occ", config).checks == ()
    unnamed = G.parse_gate_config({"metrics": {"fps": {"min": 1.0}}})
    with pytest.raises(InputError, match="^" + re.escape(
            "gate configuration: no [sweep] part for the sweep folder /sweeps/occ") + "$"):
        G.run_gate("/sweeps/occ", unnamed)


def test_sweep_not_worse_bound_uses_the_sweeps_seed(monkeypatch):
    """Unequal paired differences: the bound is the one-sided BCa bound by
    scipy.stats.bootstrap with the sweep statistics' seed (vsreplay.sweeps.summary.SEED)."""
    import scipy.stats

    from vsreplay.sweeps import stats
    from vsreplay.sweeps.summary import SEED

    res = _results()
    noise = np.array([0.1, -0.2, 0.05, 0.3])
    res.loc[res.tracker == "seed", "contour_error_mean_px"] += noise
    _sweep(monkeypatch, STATS, res)
    config = _config({"not_worse": [
        {"a": "seed", "b": "ecc", "metric": "contour_error_mean_px", "margin": 1.0}]})
    (c,) = G.run_gate("/sweeps/occ", config).checks
    d = 0.5 + noise
    ref = scipy.stats.bootstrap((d + 1.0, np.ones(4)), lambda x, y, axis=-1: np.mean(
        x - y, axis=axis), n_resamples=stats.DEFAULT_RESAMPLES, vectorized=True, paired=True,
        method="BCa", alternative="less", rng=np.random.default_rng(SEED))
    assert c.value == pytest.approx(ref.confidence_interval.high, abs=1e-9)
    assert c.passed == (c.value <= 1.0)


def test_sweep_not_worse_bound_is_the_one_of_the_sweeps_seed(monkeypatch):
    """Twelve unequal paired differences (the bootstrap distribution of their mean is
    fine enough for the bound to depend on the resamples drawn): the gate's bound is
    scipy's one-sided BCa bound with the sweep statistics' seed (SEED) to 1e-12 px, the
    same on a second call, and another seed (stats.DEFAULT_SEED) moves it by > 1e-6 px."""
    import scipy.stats

    from vsreplay.sweeps import stats
    from vsreplay.sweeps.summary import SEED

    rng = np.random.default_rng(5)
    ecc = rng.uniform(1.0, 3.0, 12)  # px
    seed = ecc + rng.normal(0.3, 0.4, 12)
    res = pd.DataFrame([{"sequence": f"s{k:02d}", "tracker": t, "contour_error_mean_px": v,
                         "precision_at_2px": 0.5}
                        for k in range(12) for t, v in (("ecc", ecc[k]), ("seed", seed[k]))])
    _sweep(monkeypatch, STATS, res)
    config = _config({"not_worse": [
        {"a": "seed", "b": "ecc", "metric": "contour_error_mean_px", "margin": 1.0}]})
    (c,) = G.run_gate("/sweeps/occ", config).checks
    (again,) = G.run_gate("/sweeps/occ", config).checks

    def bound(s):
        return scipy.stats.bootstrap(
            (seed, ecc), lambda x, y, axis=-1: np.mean(x - y, axis=axis),
            n_resamples=stats.DEFAULT_RESAMPLES, vectorized=True, paired=True, method="BCa",
            alternative="less", rng=np.random.default_rng(s)).confidence_interval.high

    assert c.value == pytest.approx(bound(SEED), abs=1e-12)  # px
    assert again.value == c.value
    assert abs(bound(stats.DEFAULT_SEED) - bound(SEED)) > 1e-6
    assert c.passed == (c.value <= 1.0)


def test_a_baseline_scored_on_another_dataset_is_refused(tmp_path):
    """Same tracker and scenario but another manifest sha256: an error naming both
    folders and the hashes' first 12 digits, unless --any-baseline; a run without a
    manifest hash (an older run) on either side is compared."""
    import json

    def with_manifest(path, sha):
        run = json.loads((path / "run.json").read_text())
        run["dataset"]["manifest_sha256"] = sha
        (path / "run.json").write_text(json.dumps(run))
        return path

    a, b = "0123456789abcdef" * 4, "fedcba9876543210" * 4
    run = with_manifest(_run(tmp_path / "run", fps=30.0), b)
    base = with_manifest(_run(tmp_path / "base", fps=25.0), a)
    config = G.parse_gate_config({"metrics": {"fps": {"min_relative": 1.0}}})
    message = (f"--baseline {base}: scored on another dataset than the run {run} (of the "
               f"same scenario, but its manifest's sha256 0123456789ab... is not "
               f"fedcba987654...: another seed, size or generation); give a baseline scored "
               f"on the same dataset, or --any-baseline to compare anyway")
    with pytest.raises(InputError, match="^" + re.escape(message) + "$"):
        G.run_gate(run, config, base)
    (c,) = G.run_gate(run, config, base, any_baseline=True).checks
    assert (c.threshold, c.passed) == (25.0, True)  # frames/s
    for run_sha, base_sha in ((None, a), (b, None), (None, None), (a, a)):
        with_manifest(run, run_sha)
        with_manifest(base, base_sha)
        (c,) = G.run_gate(run, config, base).checks
        assert (c.threshold, c.passed) == (25.0, True)
