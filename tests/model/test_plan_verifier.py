"""The learned plan verifier: its score, its negatives, its training, the planner's choice and the checkpoint writer."""

import json
import random
import shutil
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from safetensors.torch import load_file

from lerobot_robodreamer.plan_verifier import PlanVerifier
from lerobot_robodreamer.plan_verifier_training import negative_component, train_verifier, write_into_checkpoint
from lerobot_robodreamer.planner import RoboDreamerPlanner

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"
COLORS = ("red", "green", "blue", "yellow")


def test_score_is_each_plans_summed_component_log_probability():
    torch.manual_seed(0)
    verifier = PlanVerifier(image_size=8, width=8, dim=16).eval()
    first, videos = torch.rand(2, 3, 8, 8) * 2 - 1, torch.rand(3, 2, 3, 4, 8, 8) * 2 - 1
    components = [["move red block"], ["push blue block", "near green block"]]
    score = verifier.score(first, videos, components)
    assert score.shape == (3, 2) and (score <= 0).all()
    for n in range(3):
        for b in range(2):
            ids = verifier.token_ids(components[b])
            expected = F.logsigmoid(verifier(first[b].expand(len(ids), -1, -1, -1),
                                             videos[n, b, :, -1].expand(len(ids), -1, -1, -1), ids)).sum()
            torch.testing.assert_close(score[n, b], expected)
    with pytest.raises(ValueError, match="multiple of 4"):
        PlanVerifier(image_size=10)


def test_tabletop_negatives_change_one_thing_and_never_the_ambiguous_one():
    rng = random.Random(0)
    move = ["move red block", "near green block"]
    side = ["push blue block", "to the left of yellow block"]
    bowl = ["place green block", "into bowl"]
    for _ in range(100):
        verb = negative_component(move, 0, [], rng)
        assert verb.startswith("move ") and verb.endswith(" block") and verb != move[0]
        near = negative_component(move, 1, [], rng)
        assert near == "on green block" or (near.startswith("near ") and near.split()[1] in ("blue", "yellow"))
        left = negative_component(side, 1, [], rng)
        assert left != side[1] and not left.startswith("near")  # "near" overlaps "to the left of"
        assert left.endswith("yellow block") or left == "to the left of red block" or left == "to the left of green block"
        assert "bowl" not in negative_component(bowl, 1, [], rng)


def test_other_datasets_draw_negatives_from_the_same_slot_and_say_when_there_is_none():
    rng = random.Random(0)
    pool = [["open the drawer", "slowly"], ["close the drawer", "quickly"]]
    assert negative_component(pool[0], 0, pool, rng) == "close the drawer"
    assert negative_component(pool[0], 1, pool, rng) == "quickly"
    with pytest.raises(ValueError, match="No other component for slot 0"):
        negative_component(["wipe"], 0, [["wipe"]], rng)


def square_frames(episodes: int, size: int = 16) -> tuple[torch.Tensor, list[list[str]]]:
    """Episodes of a coloured square that starts at the centre and ends on the left or the right."""
    frames = torch.full((episodes, 4, 3, size, size), -1.0)
    components = []
    for e in range(episodes):
        colour, side = e % 2, (e // 2) % 2
        ends = (size // 2, size // 2, size // 2 + (3 if side else -3), size - 4 if side else 1)
        for k, x in enumerate(ends):
            frames[e, k, colour, 6:10, x:x + 3] = 1.0
        components.append([f"slide {('red', 'green')[colour]} square", f"to the {('left', 'right')[side]}"])
    return frames, components


def test_a_trained_verifier_tells_a_done_component_from_an_undone_one():
    frames, components = square_frames(16)
    verifier, log = train_verifier(frames, components, steps=150, batch_size=16, seed=0, width=8, dim=16, log_every=50)
    assert log[-1]["loss"] < log[0]["loss"]
    red_right = next(e for e, c in enumerate(components) if c == ["slide red square", "to the right"])
    first, last = frames[red_right, 0][None], frames[red_right, 3][None]
    logits = {c: verifier(first, last, verifier.token_ids([c])).item()
              for c in ("to the right", "to the left", "slide red square", "slide green square")}
    assert logits["to the right"] > 0 > logits["to the left"]
    assert logits["slide red square"] > logits["slide green square"]
    assert verifier(first, first, verifier.token_ids(["to the right"])).item() < 0  # nothing done yet


class FixedPlans(torch.nn.Module):
    """A world model stub: `sample` returns the given plans (sample-major rows)."""

    state_channels = 0

    def __init__(self, videos: torch.Tensor):
        super().__init__()
        self.videos = videos

    def sample(self, frame, instructions, components, *args, **kwargs):
        assert len(instructions) == len(self.videos)
        return self.videos


class PrefersBright(PlanVerifier):
    def score(self, first, videos, components):
        return videos.mean((2, 3, 4, 5))  # (N, B)


def test_the_planner_follows_the_plan_the_verifier_scores_highest():
    from lerobot_robodreamer.inverse_dynamics import InverseDynamicsModel

    b, n = 2, 3
    videos = torch.zeros(n * b, 3, 2, 16, 16)
    videos[1 * b + 0] += 0.5  # row 0: sample 1 is brightest
    videos[2 * b + 1] += 0.5  # row 1: sample 2
    idm = InverseDynamicsModel(state_dim=4, action_dim=4, actions_per_pair=2, backbone="small_cnn")
    planner = RoboDreamerPlanner(FixedPlans(videos), idm, 2, verifier=PrefersBright(image_size=16, width=8, dim=8))
    args = (torch.zeros(b, 3, 16, 16), torch.zeros(b, 4), ["a", "b"], [["a"], ["b"]], 2, 2, 5, 2.0)
    _, video, _ = planner.plan(*args, samples=n, select="verifier")
    assert torch.equal(video, videos[[1 * b + 0, 2 * b + 1]])
    with pytest.raises(ValueError, match="needs a planner built with a PlanVerifier"):
        RoboDreamerPlanner(FixedPlans(videos), idm, 2).plan(*args, samples=n, select="verifier")


def test_the_verifier_written_into_a_checkpoint_loads_with_the_policy(tmp_path):
    from lerobot_policy_robodreamer.modeling_robodreamer import RoboDreamerPolicy

    checkpoint = tmp_path / "ckpt"
    shutil.copytree(SHIPPED, checkpoint)
    before = load_file(checkpoint / "model.safetensors")
    verifier = PlanVerifier(image_size=32, width=16, dim=32)
    write_into_checkpoint(checkpoint, verifier, samples=4, note="plan verifier: a test")
    after = load_file(checkpoint / "model.safetensors")
    assert all(torch.equal(after[k], v) for k, v in before.items() if not k.startswith("planner.verifier."))
    config = json.loads((checkpoint / "config.json").read_text())
    assert (config["plan_select"], config["plan_samples"], config["verifier_width"], config["verifier_dim"]) == ("verifier", 4, 16, 32)
    policy = RoboDreamerPolicy.from_pretrained(str(checkpoint))
    for k, v in verifier.state_dict().items():
        assert torch.equal(policy.planner.verifier.state_dict()[k], v)
    write_into_checkpoint(checkpoint, PlanVerifier(image_size=32, width=16, dim=32), samples=4, note="again")
    assert len([k for k in load_file(checkpoint / "model.safetensors") if k.startswith("planner.verifier.")]) == len(verifier.state_dict())
    assert (checkpoint / "training_log.txt").read_text().splitlines()[-2:] == ["plan verifier: a test", "again"]
    with pytest.raises(FileNotFoundError, match="no model.safetensors"):
        write_into_checkpoint(tmp_path, verifier, samples=4, note="x")


def test_the_command_trains_on_demonstrations_and_writes_every_checkpoint(tmp_path):
    from lerobot_robodreamer.envs import make_demos
    from lerobot_robodreamer.plan_verifier_training import main

    root = tmp_path / "demos"
    make_demos.main(["--split", "train", "--episodes", "6", "--seed", "0", "--no-video", "--image-size", "32",
                     "--output", str(root)])
    checkpoints = [tmp_path / "a", tmp_path / "b"]
    for c in checkpoints:
        shutil.copytree(SHIPPED, c)
    main(["--dataset.root", str(root), "--checkpoint", str(checkpoints[0]), "--checkpoint", str(checkpoints[1]),
          "--steps", "3", "--batch-size", "4", "--samples", "4", "--log", str(tmp_path / "log.json")])
    record = json.loads((tmp_path / "log.json").read_text())
    assert record["episodes"] == 6 and record["autoencoder_round_trip"] and record["log"][-1]["step"] == 3
    a, b = (load_file(c / "model.safetensors") for c in checkpoints)
    keys = [k for k in a if k.startswith("planner.verifier.")]
    assert keys and all(torch.equal(a[k], b[k]) for k in keys)  # one verifier, written into both
    assert json.loads((checkpoints[1] / "config.json").read_text())["plan_samples"] == 4
    assert "robodreamer-train-verifier" in (checkpoints[0] / "training_log.txt").read_text().splitlines()[-1]

