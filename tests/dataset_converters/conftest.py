"""Fixtures of the converter tests: the TFDS-written RT-1 sample and tiny synthetic datasets."""

from __future__ import annotations

from pathlib import Path

import pytest
from rt1_helpers import sample_dir, write_tiny_dataset


@pytest.fixture(scope="session")
def rt1_sample() -> Path:
    """The 3-episode RT-1 sample written by tensorflow_datasets itself (tests/fixtures/README.md)."""
    return sample_dir()


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


@pytest.fixture
def tiny_dataset(tmp_path) -> Path:
    """Two shards of three 4-step episodes each."""
    return write_tiny_dataset(tmp_path / "tfds", [3, 3])
