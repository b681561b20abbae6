"""Fixtures of the converter tests: the TFDS-written RT-1 sample and tiny synthetic datasets."""

from __future__ import annotations

from pathlib import Path

import pytest
from rt1_helpers import SAMPLE_SUBPATH, shared_dir_candidates, write_tiny_dataset


@pytest.fixture(scope="session")
def rt1_sample() -> Path:
    """The 3-episode RT-1 sample written by tensorflow_datasets itself."""
    for shared in shared_dir_candidates():
        if (shared / SAMPLE_SUBPATH / "dataset_info.json").is_file():
            return shared / SAMPLE_SUBPATH
    pytest.skip(
        f"RT-1 TFDS sample not found at {[str(c / SAMPLE_SUBPATH) for c in shared_dir_candidates()]}; "
        "set ROBODREAMER_SHARED to the folder holding fixtures/rt1_tfds_sample."
    )


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


@pytest.fixture
def tiny_dataset(tmp_path) -> Path:
    """Two shards of three 4-step episodes each."""
    return write_tiny_dataset(tmp_path / "tfds", [3, 3])
