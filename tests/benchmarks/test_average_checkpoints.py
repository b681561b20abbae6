"""benchmarks/recipes/average_checkpoints.py: the mean of the tensors the checkpoints differ in, the rest kept."""

import importlib.util
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

REPO = Path(__file__).resolve().parents[2]


def load_script():
    spec = importlib.util.spec_from_file_location("average_checkpoints", REPO / "benchmarks" / "recipes" / "average_checkpoints.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def checkpoint(root: Path, world_model: torch.Tensor, shape=(3,)) -> Path:
    root.mkdir()
    idm = torch.linspace(-1, 1, 5)
    save_file({"planner.world_model.w": world_model.reshape(shape), "planner.inverse_dynamics.w": idm,
               "planner.steps": torch.tensor([7])}, root / "model.safetensors")
    (root / "config.json").write_text(f'{{"name": "{root.name}"}}')
    return root


def test_the_differing_tensors_are_averaged_and_the_shared_ones_and_base_files_kept(tmp_path):
    avg = load_script()
    base = checkpoint(tmp_path / "s0", torch.tensor([0.0, 3.0, 6.0]))
    others = [checkpoint(tmp_path / "s1", torch.tensor([3.0, 3.0, 0.0])), checkpoint(tmp_path / "s2", torch.tensor([6.0, 3.0, 3.0]))]
    averaged = avg.average(tmp_path / "soup", base, others)
    soup = load_file(tmp_path / "soup" / "model.safetensors")
    assert averaged == ["planner.world_model.w"]
    assert torch.equal(soup["planner.world_model.w"], torch.tensor([3.0, 3.0, 3.0]))
    assert torch.equal(soup["planner.inverse_dynamics.w"], torch.linspace(-1, 1, 5))
    assert torch.equal(soup["planner.steps"], torch.tensor([7]))
    assert (tmp_path / "soup" / "config.json").read_text() == '{"name": "s0"}'


def test_other_architectures_an_existing_out_and_a_lone_checkpoint_are_refused(tmp_path):
    avg = load_script()
    base = checkpoint(tmp_path / "s0", torch.zeros(4), shape=(4,))
    other = checkpoint(tmp_path / "s1", torch.zeros(4), shape=(2, 2))
    with pytest.raises(ValueError, match="build different networks"):
        avg.average(tmp_path / "soup", base, [other])
    assert not (tmp_path / "soup").exists()
    (tmp_path / "taken").mkdir()
    with pytest.raises(FileExistsError, match="nothing was overwritten"):
        avg.average(tmp_path / "taken", base, [base])
    with pytest.raises(ValueError, match="at least one OTHER"):
        avg.average(tmp_path / "soup", base, [])
