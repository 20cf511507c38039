"""Shared test set-up: this folder is on sys.path, so test modules can import ``shapes``."""

import pytest


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """``coralmeter predict`` caches descriptors under $XDG_CACHE_HOME: keep the tests' out of the home folder."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.getbasetemp() / "cache"))
