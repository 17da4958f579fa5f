"""The project's own CI gate: generate a small dataset, score it, gate it (through the CLI)."""

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from vsreplay.cli import main

pytestmark = [pytest.mark.render, pytest.mark.slow]

GATE = Path(__file__).resolve().parents[1] / ".ci" / "gate.toml"


def test_generate_score_and_gate(tmp_path, capsys):
    ds = tmp_path / "ds"
    assert main(["synth", "generate", "book-clean", "--frames", "20", "--size", "320x240",
                 "--out", str(ds), "--quiet"]) == 0
    runs = tmp_path / "runs"
    assert main(["score", str(ds), "--tracker", "seed", "--out", str(runs)]) == 0
    junit, md = tmp_path / "gate.xml", tmp_path / "gate.md"
    rc = main(["gate", str(runs), "--config", str(GATE), "--junit", str(junit),
               "--markdown", str(md)])
    out = capsys.readouterr().out
    assert rc == 0, out
    suite = ET.parse(junit).getroot()
    cases = suite.findall(".//testcase")
    assert len(cases) == 4 and not suite.findall(".//failure")
    assert "contour_error_mean_px" in md.read_text()
    # a threshold the run cannot meet fails the gate with exit status 1
    strict = tmp_path / "strict.toml"
    strict.write_text("[metrics.contour_error_mean_px]\nmax = 0.0001\n")
    assert main(["gate", str(runs), "--config", str(strict)]) == 1
    # and an unknown metric is bad input: exit 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[metrics.contour_eror]\nmax = 1.0\n")
    assert main(["gate", str(runs), "--config", str(bad)]) == 2
    assert "contour_eror" in capsys.readouterr().err
