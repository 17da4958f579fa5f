"""Shared fixtures: small generated datasets, made once per test session."""

import shutil

import pytest
from helpers import make_dataset


@pytest.fixture(scope="session")
def small_book(tmp_path_factory):
    """book-clean, 5 frames at 320x240: the format tests' dataset (read-only!)."""
    root = tmp_path_factory.mktemp("small_book")
    return make_dataset(root, "book-clean", ["frames=5", "camera.width=320", "camera.height=240",
                                             "camera.fx=300.0", "camera.fy=300.0"])


@pytest.fixture
def book_copy(small_book, tmp_path):
    """A private copy of :func:`small_book` that a test may damage."""
    dst = tmp_path / "book"
    shutil.copytree(small_book, dst)
    return dst
