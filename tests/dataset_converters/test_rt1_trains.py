"""The converted RT-1 sample is a dataset RoboDreamer trains on through lerobot-train."""

import json

import pytest
from rt1_helpers import run_convert


@pytest.mark.slow
def test_converted_sample_trains_with_lerobot_train(rt1_sample, tmp_path, run_lerobot_train):
    converted = tmp_path / "rt1"
    run_convert(rt1_sample, converted, repo_id="local/rt1_sample")
    info = json.loads((converted / "meta" / "info.json").read_text())
    assert info["fps"] == 3
    proc = run_lerobot_train(converted, tmp_path / "train", repo_id="local/rt1_sample")
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    assert (tmp_path / "train" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
