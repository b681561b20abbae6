"""benchmarks/recipes/swap_inverse_dynamics.py: one checkpoint's inverse dynamics into another, nothing else."""

import importlib.util
import json
import shutil
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"


def load_script():
    spec = importlib.util.spec_from_file_location("swap_idm", REPO / "benchmarks" / "recipes" / "swap_inverse_dynamics.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def two_copies(tmp_path: Path) -> tuple[Path, Path]:
    """Two copies of the shipped checkpoint: (into, source)."""
    into, source = tmp_path / "into", tmp_path / "source"
    shutil.copytree(SHIPPED, into)
    shutil.copytree(SHIPPED, source)
    return into, source


def test_swap_copies_the_inverse_dynamics_only_and_refuses_another_layout(tmp_path):
    swap = load_script().swap
    into, source = two_copies(tmp_path)
    donor = load_file(source / "model.safetensors")
    changed = {k: (v + 1 if k.startswith("planner.") else v) for k, v in donor.items()}  # every tensor differs
    save_file(changed, str(source / "model.safetensors"))
    n = swap(into, source)
    after, before = load_file(into / "model.safetensors"), load_file(SHIPPED / "model.safetensors")
    idm = [k for k in after if k.startswith("planner.inverse_dynamics.")]
    assert n == len(idm) > 0 and all(torch.equal(after[k], changed[k]) for k in idm)
    assert all(torch.equal(after[k], before[k]) for k in after if not k.startswith("planner.inverse_dynamics."))
    assert "swapped in" in (into / "training_log.txt").read_text().splitlines()[-1]

    cfg = json.loads((source / "config.json").read_text())
    (source / "config.json").write_text(json.dumps({**cfg, "frame_stride": 8}))
    with pytest.raises(SystemExit, match="frame_stride"):
        swap(into, source)


def test_swap_compares_the_statistics_the_processors_normalise_with_and_no_others(tmp_path):
    swap = load_script().swap
    into, source = two_copies(tmp_path)
    name = "policy_preprocessor_step_6_normalizer_processor.safetensors"
    stats = load_file(source / name)
    save_file({**stats, "episode_index.mean": stats["episode_index.mean"] + 7}, str(source / name))
    assert swap(into, source) > 0  # the dataset's episode count is no unit of the IDM's
    save_file({**stats, "action.mean": stats["action.mean"] + 0.01}, str(source / name))
    with pytest.raises(SystemExit, match="differs in observation.state, action"):
        swap(into, source)


def test_swap_brings_an_idm_input_with_its_field_and_tensors(tmp_path):
    """A donor that reads the instruction: the checkpoint gets its embedding and idm_instruction=true, and loads."""
    swap = load_script().swap
    into, source = two_copies(tmp_path)
    donor = load_file(source / "model.safetensors")
    donor["planner.inverse_dynamics.instruction_embedding.weight"] = torch.randn(1024, 256)
    save_file(donor, str(source / "model.safetensors"))
    cfg = json.loads((source / "config.json").read_text())
    (source / "config.json").write_text(json.dumps({**cfg, "idm_instruction": True}))
    swap(into, source)
    assert json.loads((into / "config.json").read_text())["idm_instruction"] is True
    after = load_file(into / "model.safetensors")
    torch.testing.assert_close(after["planner.inverse_dynamics.instruction_embedding.weight"],
                               donor["planner.inverse_dynamics.instruction_embedding.weight"])
    from lerobot_policy_robodreamer import RoboDreamerPolicy

    policy = RoboDreamerPolicy.from_pretrained(into)
    assert policy.planner.inverse_dynamics.instruction_embedding is not None
