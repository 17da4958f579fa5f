"""The HTML report: scorecard values, names, self-containment, escaping, frame strip.

Run folders come from ``score_dataset`` on a tiny generated dataset (marked ``render``)
or are written by hand (run.json and frames.parquet with chosen values), so every
printed value is checked against a number fixed here or read from run.json.
"""

import base64
import json
import re
from html.parser import HTMLParser
from types import SimpleNamespace

import cv2
import numpy as np
import pandas as pd
import pytest
from helpers import make_dataset

from vsreplay.errors import InputError
from vsreplay.replay import metrics
from vsreplay.reports import html as report
from vsreplay.reports import strip
from vsreplay.reports.html import write_report

# the scorecard columns and how the report prints them (the documented formats)
COLUMNS = [
    ("contour_error_mean_px", lambda v: f"{v:.3f}"),
    ("corner_rms_mean_px", lambda v: f"{v:.3f}"),
    ("precision_at_2px", lambda v: f"{100 * v:.1f}"),
    ("precision_at_5px", lambda v: f"{100 * v:.1f}"),
    ("failures_per_100_frames", lambda v: f"{v:.2f}"),
    ("time_median_ms", lambda v: f"{v:.2f}"),
    ("fps", lambda v: f"{v:.1f}"),
]
HEADER_UNITS = ["(px)", "(px)", "(% of scored frames)", "(% of scored frames)",
                "(per 100 frames)", "(ms/frame)", "(frames/s)"]


# --------------------------------------------------------------------------- helpers


class _Tables(HTMLParser):
    """Collects the text of every table cell, per table (by class) and row."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tables = []  # (class, rows); row = list of (tag, attrs, text)
        self._row = self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self.tables.append((a.get("class", ""), []))
        elif tag == "tr" and self.tables:
            self._row = []
            self.tables[-1][1].append(self._row)
        elif tag in ("td", "th") and self._row is not None:
            self._cell = [tag, a, ""]
            self._row.append(self._cell)

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[2] += data


def _tables(text):
    p = _Tables()
    p.feed(text)
    return p.tables


def _scorecard(text):
    rows = next(rows for cls, rows in _tables(text) if cls == "scorecard")
    header_groups, header_cols, *body = rows
    return header_groups, header_cols, body


def _svgs(text):
    return re.findall(r"<svg\b.*?</svg>", text, flags=re.S)


def _svg_texts(svg):
    return [re.sub(r"\s+", " ", t).strip()
            for t in re.findall(r"<text\b[^>]*>(.*?)</text>", svg, flags=re.S)]


def _assert_self_contained(text):
    assert not re.search(r"""\b(src|href|action|srcset|poster)\s*=\s*["']?\s*(https?:)?//""",
                         text, flags=re.I)
    assert not re.search(r"url\(\s*['\"]?\s*(https?:)?//", text, flags=re.I)
    assert "<script" not in text.lower()
    assert "<link" not in text.lower()
    assert "@import" not in text.lower()
    assert "<iframe" not in text.lower()
    for src in re.findall(r"""\bsrc\s*=\s*["']([^"']*)""", text):
        assert src.startswith("data:image/")


def _summary(**values):
    return {k: {"value": v, "unit": metrics.UNITS.get(k, "")} for k, v in values.items()}


def _write_run(path, tracker, summary, *, scenario="book-clean", seed=3, ds_path=None,
               config=None, frames=None, stage_timing=None):
    """A hand-made run folder; frames is a DataFrame (default: 10 tracked frames)."""
    path.mkdir(parents=True)
    if frames is None:
        n = 10
        frames = pd.DataFrame({
            "frame": np.arange(n), "event": ["init"] + ["track"] * (n - 1),
            "status": ["tracking"] * n, "failure": [False] * n,
            "scored": [False] + [True] * (n - 1),
            "contour_error_px": np.r_[0.0, np.linspace(0.2, 1.0, n - 1)],
            "corner_rms_px": np.r_[0.0, np.linspace(0.3, 1.5, n - 1)],
            "occluded_fraction": np.linspace(0, 0.5, n), "inview_fraction": np.ones(n),
            "step_ms": np.r_[np.nan, np.full(n - 1, 4.0)],
        })
    run = {
        "metric_spec_version": metrics.METRIC_SPEC_VERSION, "vsreplay_version": "0.1.0",
        "tracker": {"name": tracker, "config": config or {"alpha": 1.0}},
        "dataset": {"path": ds_path or str(path / "no-such-dataset"), "scenario": scenario,
                    "seed": seed, "frames": len(frames), "fps": 25.0,
                    "manifest_sha256": "0" * 64},
        "protocol": {"fail_px": 10.0, "skip_frames": 5, "reinit": "truth"},
        "summary": summary,
        "occlusion_bins": [{"occluded_from": 0.0, "occluded_to": 0.1, "frames": 2,
                            "contour_error_mean_px": 0.25, "failure_rate": 0.0}],
        "stage_timing_ms": stage_timing or {"detect": {"median_ms": 1.5, "p95_ms": 2.0},
                                            "match": {"median_ms": 2.0, "p95_ms": 3.0}},
    }
    (path / "run.json").write_text(json.dumps(run))
    frames.to_parquet(path / "frames.parquet", index=False)
    return path


SUMMARY_A = _summary(contour_error_mean_px=0.12345, corner_rms_mean_px=1.98765,
                     precision_at_2px=0.98765, precision_at_5px=1.0,
                     failures_per_100_frames=1.8181818, time_median_ms=4.5678,
                     fps=218.93, frames=10)
SUMMARY_B = _summary(contour_error_mean_px=2.5, corner_rms_mean_px=None,
                     precision_at_2px=0.25, precision_at_5px=0.5,
                     failures_per_100_frames=0.0, time_median_ms=1.234, fps=810.37,
                     frames=10)


# --------------------------------------------------------------------------- scored runs


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    """seed and ecc scored on book-clean (8 frames, 320x240): (dataset, run folders)."""
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.scoring import score_dataset

    root = tmp_path_factory.mktemp("report")
    ds_path = make_dataset(root, "book-clean", ["frames=8", "camera.width=320",
                                                "camera.height=240", "camera.fx=300.0",
                                                "camera.fy=300.0"])
    ds = open_dataset(ds_path)
    runs = [root / f"run-{name}" for name in ("seed", "ecc")]
    for name, run in zip(("seed", "ecc"), runs, strict=True):
        score_dataset(ds, name, run)
    out = root / "report.html"
    write_report(runs, out)
    return SimpleNamespace(ds=ds, runs=runs, html=out, text=out.read_text(encoding="utf-8"))


@pytest.mark.render
def test_scorecard_prints_run_json_values(scored):
    _, cols, body = _scorecard(scored.text)
    assert [c[2].strip() for c in cols] == [
        f"{h}{u}" for h, u in zip(["contour error mean", "corner RMS mean", "P@2 px",
                                   "P@5 px", "failures", "median time", "throughput"],
                                  HEADER_UNITS, strict=True)]
    by_name = {row[0][2].strip(): [c[2].strip() for c in row[1:]] for row in body}
    assert sorted(by_name) == ["ecc", "seed"]
    for run_dir in scored.runs:
        run = json.loads((run_dir / "run.json").read_text())
        expected = [fmt(run["summary"][m]["value"]) for m, fmt in COLUMNS]
        assert by_name[run["tracker"]["name"]] == expected


@pytest.mark.render
def test_report_names_spec_dataset_and_configs(scored):
    text = scored.text
    assert text.startswith("<!DOCTYPE html>")
    m = scored.ds.manifest
    assert f"metric spec {metrics.METRIC_SPEC_VERSION}" in text
    assert f"{m['scenario']} (seed {m['seed']})" in text
    # tracker configurations: one <details> per tracker with every key and value
    for run_dir in scored.runs:
        run = json.loads((run_dir / "run.json").read_text())
        name, config = run["tracker"]["name"], run["tracker"]["config"]
        assert (f"{name}: tracker configuration ({len(config)} fields; on {m['scenario']} "
                f"(seed {m['seed']}))") in text
        kv = [rows for cls, rows in _tables(text) if "kv" in cls.split()]
        pairs = {(r[0][2], r[1][2]) for rows in kv for r in rows if len(r) == 2}
        for k, v in config.items():
            assert (k, v if isinstance(v, str) else json.dumps(v)) in pairs


@pytest.mark.render
def test_report_figures_are_inline_svg_with_units(scored):
    svgs = _svgs(scored.text)
    assert len(svgs) == 3  # error by frame, precision, timing: one dataset
    texts = [_svg_texts(s) for s in svgs]
    assert "alignment error (px, log scale)" in texts[0]
    assert "frame (index)" in texts[0]
    assert "failure threshold 10 px" in texts[0]
    assert "threshold on corner RMS error (px, square-root scale)" in texts[1]
    assert "median time per tracked frame (ms)" in texts[2]
    for t in texts:  # every tracker in every figure's legend or axis
        assert {"seed", "ecc"} <= set(t)
    # ids are unique across the page (three SVGs inlined in one document)
    ids = re.findall(r'\bid="([^"]+)"', scored.text)
    assert len(ids) == len(set(ids))


@pytest.mark.render
def test_report_is_self_contained(scored):
    _assert_self_contained(scored.text)
    assert "default-src 'none'" in scored.text  # CSP: no fetch, no script


@pytest.mark.render
def test_frame_strip_shows_six_decodable_frames(scored):
    imgs = re.findall(r'<img src="data:image/jpeg;base64,([^"]+)"', scored.text)
    # 8 frames: round(linspace(0, 7, 6)) = 0 1 3 4 6 7
    assert re.findall(r"frame (\d+) · t = ", scored.text) == ["0", "1", "3", "4", "6", "7"]
    assert len(imgs) == 6
    for b64 in imgs:
        img = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[1] == 480 and img.shape[0] == 360


@pytest.mark.render
def test_frame_strip_note_when_dataset_changed(scored, tmp_path):
    run = tmp_path / "run"
    import shutil

    shutil.copytree(scored.runs[0], run)
    data = json.loads((run / "run.json").read_text())
    data["dataset"]["manifest_sha256"] = "f" * 64
    (run / "run.json").write_text(json.dumps(data))
    text = write_report([run], tmp_path / "r.html").read_text()
    assert "<img" not in text
    assert "is not the one scored (its manifest.json sha256 differs" in text


# --------------------------------------------------------------------------- hand-made runs


def test_scorecard_formats_best_and_missing(tmp_path):
    ds = str(tmp_path / "ds")
    a = _write_run(tmp_path / "a", "alpha", SUMMARY_A, ds_path=ds)
    b = _write_run(tmp_path / "b", "beta", SUMMARY_B, ds_path=ds)
    c = _write_run(tmp_path / "c", "alpha", SUMMARY_B, scenario="occlusion-sweep", seed=4)
    text = write_report([a, b, c], tmp_path / "r.html").read_text()
    groups, cols, body = _scorecard(text)
    assert [(g[2].strip(), g[1].get("colspan")) for g in groups[1:]] == [
        ("book-clean (seed 3)", "7"), ("occlusion-sweep (seed 4)", "7")]
    assert len(cols) == 14
    rows = {r[0][2].strip(): r[1:] for r in body}
    assert [c[2] for c in rows["alpha"]] == [
        "0.123", "1.988", "98.8", "100.0", "1.82", "4.57", "218.9",
        "2.500", "—", "25.0", "50.0", "0.00", "1.23", "810.4"]
    # beta did not run on occlusion-sweep: empty cells
    assert [c[2] for c in rows["beta"]] == [
        "2.500", "—", "25.0", "50.0", "0.00", "1.23", "810.4"] + [""] * 7
    # best of book-clean in bold: alpha's errors and precisions, beta's failures, time, fps
    best = {name: [("best" in c[1].get("class", "")) for c in cells[:7]]
            for name, cells in rows.items()}
    assert best["alpha"] == [True, True, True, True, False, False, False]
    assert best["beta"] == [False, False, False, False, True, True, True]
    # a single tracker on occlusion-sweep: nothing to compare, nothing in bold
    assert not any("best" in c[1].get("class", "") for c in rows["alpha"][7:])


def test_hostile_strings_are_escaped(tmp_path):
    evil = "<script>alert(1)</script>"
    frames = pd.DataFrame({
        "frame": np.arange(6), "event": ["init", "track", "track", "skip", "init", "track"],
        "status": ["tracking"] * 6, "failure": [False, False, True, False, False, False],
        "scored": [False, True, False, False, False, True],
        "contour_error_px": [0.0, 0.5, 12.0, np.nan, 0.0, 0.7],
        "occluded_fraction": np.zeros(6), "inview_fraction": np.ones(6),
        "step_ms": [np.nan, 3.0, 3.0, np.nan, np.nan, 3.0]})
    run = _write_run(tmp_path / "evil", evil, SUMMARY_A,
                     scenario='"><img src=x onerror=alert(2)>',
                     ds_path="/nowhere/<b>bold</b>",
                     config={"k<i>": "</details><script>alert(3)</script>"},
                     stage_timing={"<u>stage</u>": {"median_ms": 1.0, "p95_ms": 1.0}},
                     frames=frames)
    out = write_report([run], tmp_path / "r.html", title="<h1>title</h1>")
    text = out.read_text()
    assert "<script" not in text.lower()
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert "<img src=x" not in text
    assert "&#34;&gt;&lt;img src=x onerror=alert(2)&gt;" in text
    assert "<b>bold</b>" not in text and "/nowhere/&lt;b&gt;bold&lt;/b&gt;" in text
    assert "&lt;/details&gt;&lt;script&gt;alert(3)&lt;/script&gt;" in text
    assert "<h1>title</h1>" not in text and "<title>&lt;h1&gt;title&lt;/h1&gt;</title>" in text
    assert "<u>" not in text
    # the SVG figures hold the name as escaped text, and the failure in the legend
    texts = [_svg_texts(s) for s in _svgs(text)]
    assert len(texts) == 3
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in texts[0]  # error legend
    assert "&lt;script&gt;alert(1)&lt;/script&gt; (contour)" in texts[1]  # no corner column
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in texts[2]  # timing y axis
    assert "&lt;u&gt;stage&lt;/u&gt;" in texts[2]
    assert "failure" in texts[0]
    # the dataset is not there: a note, no frames
    assert "<img" not in text
    assert "frames not shown:" in text
    _assert_self_contained(text)


def test_names_are_not_mathtext_nor_hidden_legend_labels(tmp_path):
    ds = str(tmp_path / "ds")
    runs = [_write_run(tmp_path / "a", "$x^2$", SUMMARY_A, ds_path=ds),
            _write_run(tmp_path / "b", "_private", SUMMARY_B, ds_path=ds)]
    svgs = _svgs(write_report(runs, tmp_path / "r.html").read_text())
    legend = _svg_texts(svgs[0])
    assert "$x^2$" in legend  # the literal text, not a rendered formula
    assert "_private" in legend  # shown (matplotlib hides labels starting with "_")


def test_same_tracker_twice_on_a_dataset_gets_folder_names(tmp_path):
    ds = str(tmp_path / "ds")
    a = _write_run(tmp_path / "run-a", "seed", SUMMARY_A, ds_path=ds)
    b = _write_run(tmp_path / "run-b", "seed", SUMMARY_B, ds_path=ds)
    _, _, body = _scorecard(write_report([a, b], tmp_path / "r.html").read_text())
    assert [r[0][2].strip() for r in body] == ["seed [run-a]", "seed [run-b]"]


def test_thumbnail_draws_truth_and_tracker_where_they_are():
    img = np.full((240, 320, 3), 128, np.uint8)
    t = np.linspace(0, 1, 200, endpoint=False)
    # a rectangle (20, 20)-(300, 220) traced along its perimeter
    side = np.floor(t * 4).astype(int)
    f = t * 4 - side
    corners = np.array([[20, 20], [300, 20], [300, 220], [20, 220], [20, 20]], float)
    truth = corners[side] + f[:, None] * (corners[side + 1] - corners[side])
    tracked = truth + np.array([0.0, 30.0])  # 30 px lower
    flags = np.zeros(len(truth), np.uint8)
    run = SimpleNamespace(contours=np.stack([tracked]), color="#1f77b4")
    thumb, zoom = strip._thumbnail(img, truth, flags, [run], 0)
    assert zoom is None  # the box reaches the image border: the whole frame, 320 -> 480
    assert thumb.shape == (360, 480, 3)
    s = 480 / 320

    def at(u, v):
        return thumb[round((v + 0.5) * s - 0.5), round((u + 0.5) * s - 0.5)].astype(int)

    g = at(160, 20)  # top edge of the truth: greenish band
    assert g[1] > g[0] + 40 and g[1] > g[2] + 40
    b = at(160, 50)  # top edge of the tracked contour: the tracker's blue
    assert np.abs(b - [0x1f, 0x77, 0xb4]).max() < 40
    assert np.array_equal(at(160, 120), [128, 128, 128])  # inside: untouched


def test_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="no run folder given"):
        write_report([], tmp_path / "r.html")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"empty: not a vsreplay run folder"):
        write_report([tmp_path / "empty"], tmp_path / "r.html")
    run = _write_run(tmp_path / "run", "t", SUMMARY_A)
    data = json.loads((run / "run.json").read_text())
    del data["tracker"]["name"]
    (run / "run.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"run\.json: field 'tracker\.name' missing"):
        write_report([run], tmp_path / "r.html")
    data["tracker"]["name"] = "t"
    data["summary"]["fps"] = 3.0
    (run / "run.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"field 'summary\.fps': expected an object"):
        write_report([run], tmp_path / "r.html")
    assert not (tmp_path / "r.html").exists()


def test_format_metric():
    assert report.format_metric("contour_error_mean_px", 0.0004) == "0.000"
    assert report.format_metric("precision_at_2px", 0.5) == "50.0"
    assert report.format_metric("fps", None) == "—"
    assert report.format_metric("fps", float("nan")) == "—"
    assert report.format_metric("frames", 12) == "12"
    assert report.format_metric("nis_mean_per_dof", 0.0231104925) == "0.02311"


def test_tracker_colours_are_fixed_across_reports():
    from vsreplay.reports.figures import TRACKER_COLORS, tracker_colors

    a = tracker_colors(["seed", "ecc"])
    b = tracker_colors(["klt", "ecc", "seed", "mine"])
    assert a["seed"] == b["seed"] == TRACKER_COLORS["seed"]
    assert a["ecc"] == b["ecc"] == TRACKER_COLORS["ecc"]
    assert b["mine"] not in TRACKER_COLORS.values()
    c = tracker_colors(["seed [a]", "seed [b]", "x", "y"])
    assert c["seed [a]"] == TRACKER_COLORS["seed"] and len(set(c.values())) == 4
    # any other name: the same colour in every report that does not hold a clash
    assert tracker_colors(["trax:mine"])["trax:mine"] == \
        tracker_colors(["ecc", "trax:mine", "seed"])["trax:mine"]
    assert set(TRACKER_COLORS) == {"seed", "ecc", "klt", "orb", "sift"}
