"""Shared fixtures: small generated datasets, made once per test session."""

import shutil

import pytest
from helpers import KERNEL_FRAMES, KERNEL_SCENARIOS, make_dataset


@pytest.fixture(scope="session")
def small_book(tmp_path_factory):
    """book-clean, 5 frames at 320x240: the format tests' dataset (read-only!)."""
    root = tmp_path_factory.mktemp("small_book")
    return make_dataset(root, "book-clean", ["frames=5", "camera.width=320", "camera.height=240",
                                             "camera.fx=300.0", "camera.fy=300.0"])


@pytest.fixture(scope="session")
def kernel_datasets(tmp_path_factory):
    """KERNEL_SCENARIOS at 320x240, KERNEL_FRAMES frames each (read-only!): name ->
    Dataset; the compiled stages' tests (test_match_loop, test_measure_kernel) share them."""
    from vsreplay.dataset import open_dataset
    from vsreplay.synth.generate import generate, with_image_size
    from vsreplay.synth.scenarios import load_scenario
    from vsreplay.synth.spec import parse_spec

    root = tmp_path_factory.mktemp("kernel_datasets")
    out = {}
    for name in KERNEL_SCENARIOS:
        spec, path = load_scenario(name)
        spec = with_image_size(spec, 320, 240)
        spec = parse_spec({**spec.resolved(), "frames": KERNEL_FRAMES}, spec.name)
        out[name] = open_dataset(generate(spec, root / name, base_dir=path.parent))
    return out


@pytest.fixture
def book_copy(small_book, tmp_path):
    """A private copy of :func:`small_book` that a test may damage."""
    dst = tmp_path / "book"
    shutil.copytree(small_book, dst)
    return dst


# --------------------------------------------------------------------------- durations
# The suite's time per test file (set-up, call and tear-down summed), printed at the end
# of every run, so that a file that became slow is seen (the tests are flat: a file is
# the unit a directory would be; docs/tests.md says why).
_FILE_SECONDS = {}
SLOWEST_FILES = 12


def pytest_runtest_logreport(report):
    path = report.nodeid.split("::", 1)[0]
    _FILE_SECONDS[path] = _FILE_SECONDS.get(path, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter):
    if not _FILE_SECONDS:
        return
    total = sum(_FILE_SECONDS.values())
    terminalreporter.section(f"time per test file (s), the {SLOWEST_FILES} slowest")
    for path, seconds in sorted(_FILE_SECONDS.items(), key=lambda kv: -kv[1])[:SLOWEST_FILES]:
        terminalreporter.write_line(f"{seconds:8.1f}  {100 * seconds / total:4.1f} %  {path}")
    terminalreporter.write_line(f"{total:8.1f}  in all, {len(_FILE_SECONDS)} files")
