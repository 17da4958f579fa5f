"""The dataset format: streaming reader, validation, bad input, atomic writing."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import make_dataset

from vsreplay.cli import main
from vsreplay.dataset import ImageFolder, open_dataset, read_corner_file, validate_dataset
from vsreplay.errors import DatasetError, InputError

pytestmark = pytest.mark.render


def _tree_bytes(root):
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_reader_streams_what_was_written(small_book):
    ds = open_dataset(small_book)
    report = validate_dataset(ds)
    assert report["frames"] == 5 and report["images"] == 6  # 5 frames + reference
    uv, flags = ds.contours()
    assert uv.shape == (5, 1024, 2) and flags.shape == (5, 1024)
    frames = list(ds.frames())
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    for f in frames:
        assert f.image.shape == (240, 320, 3) and f.image.dtype == np.uint8
        np.testing.assert_array_equal(f.contour_uv, uv[f.index])
        assert f.time_s == pytest.approx(f.index / 25.0)
        png = cv2.imread(str(small_book / "frames" / f"{f.index:06d}.png"))
        np.testing.assert_array_equal(f.image, png[..., ::-1])
    # the truth's units are in the manifest and in the Parquet schema
    import pyarrow.parquet as pq

    schema = pq.read_schema(small_book / "truth.parquet")
    assert schema.field("corner0_u").metadata[b"unit"] == b"px"
    assert ds.manifest["truth"]["units"]["obj2cam_03"] == "m"


def test_validate_cli_accepts_a_good_dataset(small_book, capsys):
    rc, out, _ = _cli(capsys, "synth", "validate", small_book)
    assert rc == 0 and "valid (5 frames, " in out


@pytest.mark.parametrize("damage, message", [
    ("tamper_truth", r"truth.parquet: sha256 mismatch \(the file was altered\)"),
    ("missing_frame", r"frames/000002.png \(frame 2\): missing"),
    ("truncate_frame", r"frames/000003.png \(frame 3\): truncated: \d+ bytes, expected \d+"),
    ("extra_file", r"frames/000099.png \(frame 99\): not listed in manifest.json"),
    ("format_version", r"field 'format_version': this vsreplay reads version 1, found 7"),
    ("no_manifest", r"manifest.json: missing; .* is not a complete vsreplay dataset"),
])
def test_damaged_datasets_give_one_clear_line_and_exit_2(book_copy, capsys, damage, message):
    if damage == "tamper_truth":
        p = book_copy / "truth.parquet"
        data = bytearray(p.read_bytes())
        data[len(data) // 2] ^= 0xFF
        p.write_bytes(bytes(data))
    elif damage == "missing_frame":
        (book_copy / "frames/000002.png").unlink()
    elif damage == "truncate_frame":
        p = book_copy / "frames/000003.png"
        p.write_bytes(p.read_bytes()[:1000])
    elif damage == "extra_file":
        shutil.copy(book_copy / "frames/000000.png", book_copy / "frames/000099.png")
    elif damage == "format_version":
        m = json.loads((book_copy / "manifest.json").read_text())
        m["format_version"] = 7
        (book_copy / "manifest.json").write_text(json.dumps(m))
    else:
        (book_copy / "manifest.json").unlink()
    with pytest.raises(DatasetError, match=message):
        validate_dataset(open_dataset(book_copy))
    rc, out, err = _cli(capsys, "synth", "validate", book_copy)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("vsreplay: error: ")


@pytest.mark.parametrize("override, message", [
    ("clutter.densty=3", r"field 'clutter.densty': unknown key"),
    ("camera.width=\"wide\"", r"field 'camera.width': Input should be a valid integer"),
    ("camera.noise_std=-1.0", r"field 'camera.noise_std': Input should be greater than or "
                              r"equal to 0"),
    ("target.kind=\"hexagon\"", r"field 'target': Input tag 'hexagon'"),
])
def test_bad_specs_fail_before_touching_an_existing_dataset(book_copy, capsys, override,
                                                            message):
    before = _tree_bytes(book_copy)
    rc, _, err = _cli(capsys, "synth", "generate", "book-clean", "--frames", "2", "--out",
                      book_copy, "--force", "--set", override)
    assert rc == 2
    assert err.startswith("vsreplay: error: ") and "book-clean.toml" in err
    import re

    assert re.search(message, err), err
    assert _tree_bytes(book_copy) == before
    assert [p.name for p in book_copy.parent.iterdir()] == ["book"]  # no partial left


def test_generate_refuses_an_existing_dataset_without_force(book_copy, capsys):
    before = _tree_bytes(book_copy)
    rc, _, err = _cli(capsys, "synth", "generate", "book-clean", "--frames", "2", "--out",
                      book_copy, "--quiet")
    assert rc == 2 and "already exists; choose another --out or use --force" in err
    assert _tree_bytes(book_copy) == before


def test_unknown_scenario_and_bad_size(capsys, tmp_path):
    rc, _, err = _cli(capsys, "synth", "generate", "no-such-scene", "--out", tmp_path / "x")
    assert rc == 2 and "scenario 'no-such-scene': not in the catalogue" in err
    assert "book-clean" in err  # lists what is known
    with pytest.raises(SystemExit) as e:
        main(["synth", "generate", "book-clean", "--size", "640by480"])
    assert e.value.code == 2


def test_generate_info_and_sheet_through_the_cli(tmp_path, capsys):
    out = tmp_path / "sq"
    rc, text, _ = _cli(capsys, "synth", "generate", "stereo-square", "--frames", "3", "--out",
                       out, "--quiet", "--seed", "11")
    assert rc == 0 and f"wrote {out}" in text
    m = json.loads((out / "manifest.json").read_text())
    assert m["seed"] == 11 and m["frames"] == 3 and m["stereo"]["baseline_m"] == 0.118
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["left", "right"]
    rc, text, _ = _cli(capsys, "synth", "info", out, "--sheet", tmp_path / "sheet.png")
    assert rc == 0 and "stereo-square" in text
    sheet = cv2.imread(str(tmp_path / "sheet.png"))
    assert sheet.shape[1] == 1600 and sheet.shape[0] >= 300


def test_size_override_scales_the_intrinsics(tmp_path, capsys):
    out = tmp_path / "small"
    rc, _, _ = _cli(capsys, "synth", "generate", "book-clean", "--frames", "1", "--size",
                    "320x240", "--out", out, "--quiet")
    assert rc == 0
    K = np.array(json.loads((out / "manifest.json").read_text())["camera"]["K"])
    np.testing.assert_allclose(K, [[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1]])


def _partial_dirs(parent, name):
    return [p for p in parent.iterdir() if p.name.startswith(f".{name}.partial-")]


def test_killed_generation_leaves_nothing_valid_and_rerun_gives_same_bytes(tmp_path):
    args = ["book-clean", "--frames", "30", "--size", "320x240", "--quiet"]
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "vsreplay.cli", "synth", "generate", *args, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        parts = _partial_dirs(tmp_path, "killed")
        if parts and len(list((parts[0] / "frames").glob("*.png"))) >= 5:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    (partial,) = _partial_dirs(tmp_path, "killed")
    with pytest.raises(DatasetError, match=r"manifest\.json: missing"):
        validate_dataset(open_dataset(partial))
    assert main(["synth", "validate", str(partial)]) == 2
    # a re-run cleans the dead run's partial folder and writes the same bytes
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    assert not _partial_dirs(tmp_path, "killed")
    clean = tmp_path / "clean"
    assert main(["synth", "generate", *args, "--out", str(clean)]) == 0
    assert _tree_bytes(out) == _tree_bytes(clean)


def test_sigterm_removes_the_partial_folder(tmp_path):
    out = tmp_path / "termed"
    cmd = [sys.executable, "-m", "vsreplay.cli", "synth", "generate", "book-clean", "--frames",
           "40", "--size", "320x240", "--quiet", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not _partial_dirs(tmp_path, "termed"):
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and b"interrupted" in err
    assert not out.exists() and not _partial_dirs(tmp_path, "termed")


def test_sigterm_to_a_benchmark_removes_its_partial_dataset(tmp_path):
    """The benchmarks generate datasets into a cache; killed with SIGTERM while one is
    being written, they leave no hidden partial folder behind (the CLI's rule)."""
    bench = Path(__file__).resolve().parents[1] / "bench" / "bench_catalogue.py"
    cache = tmp_path / "cache"
    cmd = [sys.executable, str(bench), "--scenario", "book-clean", "--sizes", "320x240",
           "--frames", "40", "--trackers", "seed", "--cache", str(cache)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(cache.glob(".*.partial-*")):
        time.sleep(0.05)
    assert list(cache.glob(".*.partial-*")), "the benchmark never started writing"
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    assert not list(cache.glob(".*.partial-*")) and not list(cache.glob("book-clean-*"))


# --------------------------------------------------------------------------- image folders


def _write_folder(root, n, ext=".png"):
    (root / "frames").mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i in range(n):
        img = rng.integers(0, 255, (24, 32), dtype=np.uint8)
        cv2.imwrite(str(root / "frames" / f"img{i:03d}{ext}"), img)
    return root


@pytest.mark.parametrize("ext", [".png", ".pgm"])
def test_image_folder_reads_frames_and_corners(tmp_path, ext):
    root = _write_folder(tmp_path / "rec", 3, ext)
    lines = ["# x1 y1 x2 y2 x3 y3 x4 y4", "1 2 3 4 5 6 7 8", "1,2,3,4,5,6,7,8.5",
             "0 0 10 0 10 10 0 10"]
    (root / "corners.txt").write_text("\n".join(lines) + "\n")
    folder = ImageFolder(root, fps=10.0)
    frames = list(folder.frames())
    assert len(frames) == 3 and frames[1].time_s == pytest.approx(0.1)
    assert frames[0].image.shape == (24, 32) and frames[0].image.dtype == np.uint8
    assert frames[1].truth["corner3_v"] == 8.5 and frames[2].truth["corner1_u"] == 10.0
    assert folder.corners.shape == (3, 4, 2)


def test_image_folder_errors(tmp_path):
    with pytest.raises(InputError, match=r"no \*.png or \*.pgm frames found"):
        ImageFolder(tmp_path)
    root = _write_folder(tmp_path / "rec", 2)
    (root / "c.txt").write_text("1 2 3 4 5 6 7 8\n1 2 3 x 5 6 7 8\n")
    with pytest.raises(InputError, match=r"c.txt:2: expected 8 numbers"):
        read_corner_file(root / "c.txt")
    (root / "c.txt").write_text("1 2 3 4 5 6 7 8\n")
    with pytest.raises(InputError, match=r"1 corner lines for 2 frames"):
        ImageFolder(root, corners=root / "c.txt")
    (root / "frames" / "img001.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match=r"img001.png \(frame 1\): not a decodable image "
                       r"\(expected a PNG or PNM file, found no PNG or PNM signature\)$"):
        ImageFolder(root)  # refused from the headers, before any frame is read


def test_determinism_within_a_process(tmp_path, small_book):
    again = make_dataset(tmp_path, "book-clean", ["frames=5", "camera.width=320",
                                                  "camera.height=240", "camera.fx=300.0",
                                                  "camera.fy=300.0"])
    assert _tree_bytes(again) == _tree_bytes(small_book)
    assert os.path.getsize(again / "truth.parquet") > 0


def _rss_file_mb():
    from pathlib import Path

    text = Path("/proc/self/status").read_text()
    return int(text.split("RssFile:")[1].split()[0]) / 1024


def test_release_pages_drops_what_a_mapping_made_resident(tmp_path):
    from vsreplay.dataset.reader import release_pages

    a = np.lib.format.open_memmap(tmp_path / "a.npy", "w+", np.float64, (64, 1 << 16))
    a[:] = 1.0  # 32 MiB of written pages
    r = np.load(tmp_path / "a.npy", mmap_mode="r")
    before = _rss_file_mb()
    assert float(r[:, ::512].sum()) == 64 * 128  # touches every page of the read mapping
    touched = _rss_file_mb()
    release_pages(a, r[5], np.zeros(3))  # a view and a plain array are fine too
    after = _rss_file_mb()
    assert touched - after > 40, (before, touched, after)  # MB: both mappings dropped
    assert float(np.load(tmp_path / "a.npy")[63, -1]) == 1.0  # written pages were flushed
