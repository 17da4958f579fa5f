"""Cached units are verified, not trusted: a sweep reuses a unit only when every file is
what the unit wrote (its digest, written last); one byte changed in any file of a render
or a score unit makes the next run recompute that unit and only that unit, and say so,
with the same results byte for byte; ``sweep --verify`` checks without computing; the
demo renders its dataset again when its files changed."""

import json
import shutil

import pytest

from vsreplay.cli import main

SPEC = ('name = "digests"\nscenario = "book-clean"\nset = ["frames=3", "camera.width=96", '
        '"camera.height=72", "camera.fx=90.0", "camera.fy=90.0"]\ntrackers = ["klt"]\n')


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("digests")
    (root / "s.toml").write_text(SPEC)
    assert main(["sweep", str(root / "s.toml"), "--out", str(root / "out"), "--workers", "1",
                 "--quiet"]) == 0
    units = root / "out" / "units"
    (dataset,) = [p for p in (units / "datasets").iterdir() if not p.name.startswith(".")]
    (run,) = [p for p in (units / "runs").iterdir() if not p.name.startswith(".")]
    return root, dataset, run


def _files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file())


def _counts(out):
    return json.loads((out / "sweep.json").read_text())["counts"]


def _rerun(root, out, capsys):
    capsys.readouterr()
    assert main(["sweep", str(root / "s.toml"), "--out", str(out), "--workers", "1",
                 "--quiet"]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("which", ["dataset", "run"])
def test_one_byte_changed_in_any_file_recomputes_that_unit_only(sweep, tmp_path, capsys,
                                                                which):
    root, dataset, run = sweep
    target = dataset if which == "dataset" else run
    original = (root / "out" / "results.parquet").read_bytes()
    files = _files(target)
    assert len(files) >= (8 if which == "dataset" else 3)
    for rel in files:
        out = tmp_path / f"{which}-{str(rel).replace('/', '_')}"
        shutil.copytree(root / "out", out, symlinks=True)
        f = out / "units" / target.parent.name / target.name / rel
        data = bytearray(f.read_bytes())
        data[len(data) // 2] ^= 0x01  # one bit of one byte
        f.write_bytes(bytes(data))
        printed = _rerun(root, out, capsys)
        # the tampered unit recomputed and said so; with the dataset made again (the same
        # bytes), the score unit's input is unchanged: it is reused
        assert _counts(out) == {"recomputed": 1}, \
            (rel, _counts(out))
        assert "recomputed 1 unit whose files changed" in printed, printed
        assert f"{rel.as_posix()} changed since it was written" in printed, printed
        assert (out / "results.parquet").read_bytes() == original, rel
        assert main(["sweep", str(root / "s.toml"), "--out", str(out), "--verify"]) == 0


def test_verify_checks_every_unit_without_computing(sweep, tmp_path, capsys):
    root, _, run = sweep
    out = tmp_path / "out"
    shutil.copytree(root / "out", out, symlinks=True)
    capsys.readouterr()
    assert main(["sweep", str(root / "s.toml"), "--out", str(out), "--verify"]) == 0
    assert "2 of 2 units as they were written" in capsys.readouterr().out
    summary = json.loads((out / "units" / "runs" / run.name / "run.json").read_text())
    summary["summary"]["contour_error_mean_px"]["value"] = 999.0
    (out / "units" / "runs" / run.name / "run.json").write_text(json.dumps(summary))
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert main(["sweep", str(root / "s.toml"), "--out", str(out), "--verify"]) == 1
    printed = capsys.readouterr().out
    assert "1 of 2 units as they were written" in printed
    assert f"score {run.name}: run.json changed since it was written" in printed
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before  # nothing computed


def test_a_unit_without_its_digest_is_not_trusted(sweep, tmp_path, capsys):
    root, _, run = sweep
    out = tmp_path / "out"
    shutil.copytree(root / "out", out, symlinks=True)
    (out / "units" / "runs" / f".{run.name}.digest.json").unlink()
    printed = _rerun(root, out, capsys)
    assert _counts(out) == {"recomputed": 1}
    assert "no digest" in printed
    assert (out / "results.parquet").read_bytes() == \
        (root / "out" / "results.parquet").read_bytes()


def test_the_demo_renders_its_dataset_again_when_its_files_changed(tmp_path, capsys):
    args = ["demo", "--scenario", "book-clean", "--frames", "3", "--out",
            str(tmp_path / "ds"), "--runs", str(tmp_path / "runs")]
    assert main(args) == 0
    capsys.readouterr()
    frame = tmp_path / "ds" / "frames" / "000001.png"
    good = frame.read_bytes()
    assert main(args) == 0
    assert "its files as they were written" in capsys.readouterr().out
    tampered = bytearray(good)
    tampered[-20] ^= 0xFF
    frame.write_bytes(bytes(tampered))
    assert main(args) == 0
    assert "rendered again: frames/000001.png changed since it was written" in \
        capsys.readouterr().out
    assert frame.read_bytes() == good  # the same bytes again
