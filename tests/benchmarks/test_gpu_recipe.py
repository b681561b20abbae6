"""benchmarks/recipes/gpu: the float16 checkpoint copies that travel to the GPU machine, and the PyAV stand-in."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

REPO = Path(__file__).resolve().parents[2]
GPU = REPO / "benchmarks" / "recipes" / "gpu"


def load_script():
    spec = importlib.util.spec_from_file_location("half_checkpoint", GPU / "half_checkpoint.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def checkpoint(root: Path) -> Path:
    root.mkdir()
    weights = {"w": torch.randn(64, 64, generator=torch.Generator().manual_seed(0)), "steps": torch.arange(3)}
    save_file(weights, root / "model.safetensors")
    (root / "config.json").write_text('{"type": "robodreamer"}')
    return root


def test_half_then_full_keeps_the_files_and_rounds_each_weight_by_at_most_fp16s_precision(tmp_path):
    half = load_script()
    src = checkpoint(tmp_path / "src")
    half.main(["half", str(src), str(tmp_path / "half")])
    half.main(["full", str(tmp_path / "half"), str(tmp_path / "back")])
    small, back, orig = (load_file(tmp_path / d / "model.safetensors") for d in ("half", "back", "src"))
    assert small["w"].dtype == torch.float16 and back["w"].dtype == torch.float32
    assert torch.equal(back["steps"], orig["steps"]) and back["steps"].dtype == torch.int64  # integers untouched
    rel = ((back["w"] - orig["w"]).abs() / orig["w"].abs()).max()
    assert 0 < rel <= 2**-11  # rounded, by at most half a unit in float16's last place
    assert (tmp_path / "back" / "config.json").read_text() == '{"type": "robodreamer"}'
    assert (tmp_path / "half" / "model.safetensors").stat().st_size < 0.6 * (src / "model.safetensors").stat().st_size


def test_half_refuses_a_folder_without_weights_and_an_existing_destination(tmp_path):
    half = load_script()
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no model.safetensors"):
        half.convert(tmp_path / "empty", tmp_path / "out", torch.float16)
    src, dst = checkpoint(tmp_path / "src"), tmp_path / "dst"
    dst.mkdir()
    (dst / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="nothing was overwritten"):
        half.convert(src, dst, torch.float16)
    assert (dst / "keep.txt").read_text() == "mine"


def test_the_av_stand_in_lets_lerobot_import_and_fails_clearly_when_video_is_used():
    code = ("import av, lerobot.datasets.video_utils, lerobot.scripts.lerobot_train\n"
            "assert av.__file__.startswith(%r)\n"
            "try:\n    av.open('clip.mp4')\nexcept ImportError as e:\n    print(e)\n") % str(GPU / "av_stub")
    env = {**os.environ, "PYTHONPATH": f"{GPU / 'av_stub'}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "av.open needs PyAV, which is not installed here" in out.stdout
