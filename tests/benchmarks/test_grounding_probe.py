"""The grounding probe: counterfactual instructions, clip windows, and gaps that see whether language is used."""

from __future__ import annotations

import random

import pytest
import torch

from bench_scripts import load_benchmark


@pytest.fixture(scope="module")
def probe():
    return load_benchmark("tabletop_grounding_probe")


def tiny_world_model(seed: int = 0):
    from lerobot_robodreamer.text_encoding import make_text_encoder
    from lerobot_robodreamer.video_unet import VideoUNetConfig
    from lerobot_robodreamer.world_model import VideoWorldModel

    torch.manual_seed(seed)
    cfg = VideoUNetConfig(channels=(16, 32), attention_levels=(False, True), cond_dim=32, norm_groups=4)
    return VideoWorldModel(cfg, make_text_encoder("hashed", 32, None, 512, 16), num_train_timesteps=50,
                           whole_instruction_prob=0.0, ema_decay=0.9)


def test_counterfactuals_change_exactly_the_named_part(probe):
    from lerobot_robodreamer.envs.tasks import parse_task

    rng = random.Random(0)
    for _ in range(20):
        text = "push blue block to the left of red block"
        obj = parse_task(probe.counterfactual(text, "object", rng))
        assert (obj.verb, obj.relation, obj.ref) == ("push", "to the left of", "red") and obj.obj not in ("blue", "red")
        ref = parse_task(probe.counterfactual(text, "reference", rng))
        assert (ref.verb, ref.obj, ref.relation) == ("push", "blue", "to the left of") and ref.ref not in ("blue", "red")
    assert probe.counterfactual("pick red block", "reference", rng) is None  # no reference block to change
    assert probe.counterfactual("pick red block", "none", rng) is None
    others = ["pick red block", "pick green block"]
    assert probe.counterfactual("pick red block", "instruction", rng, others) == "pick green block"
    with pytest.raises(ValueError, match="other instructions"):
        probe.counterfactual("pick red block", "instruction", rng, ["pick red block"])
    with pytest.raises(ValueError, match="Unknown counterfactual 'colour'"):
        probe.counterfactual("pick red block", "colour", rng)


def test_clips_are_windows_of_one_episode_at_the_plan_stride(probe, synthetic_dataset):
    demos = load_benchmark("tabletop_idm_probe").load_demos(synthetic_dataset, 16)
    clips = probe.sample_clips(demos, stride=3, plan_frames=4, n=30, seed=0)
    assert clips["first"].shape == (30, 3, 16, 16) and clips["future"].shape == (30, 3, 4, 16, 16)
    assert len(set(clips["start"].tolist())) == 30  # distinct windows
    # 3 episodes of 24 frames hold 3 x 12 windows of 12 steps: asking for more gives every one once
    assert len(probe.sample_clips(demos, stride=3, plan_frames=4, n=100, seed=0)["texts"]) == 36
    for i, start in enumerate(clips["start"].tolist()):
        assert demos["episode"][start + 12] == demos["episode"][start]  # the whole window in one episode
        torch.testing.assert_close(clips["first"][i], demos["frames"][start])
        torch.testing.assert_close(clips["future"][i, :, 3], demos["frames"][start + 12])
        assert clips["texts"][i] == demos["tasks"][int(demos["task_index"][start])]
        episode = demos["episode"] == demos["episode"][start]
        torch.testing.assert_close(clips["goal"][i], demos["frames"][episode.nonzero().max()])  # the episode's last frame
        assert clips["goal_row"][i] == episode.nonzero().max()
        assert clips["episode"][i] == demos["episode"][start]
    with pytest.raises(ValueError, match="No episode is longer"):
        probe.sample_clips(demos, stride=10, plan_frames=4, n=4, seed=0)  # 24-frame episodes, 40-step window


def direction_clips(n: int, seed: int) -> dict:
    """Clips whose instruction says which way the block goes; the truth is also written into pixel (0, 0)."""
    g = torch.Generator().manual_seed(seed)
    first, texts = torch.zeros(n, 3, 8, 8), []
    for i in range(n):
        right = bool(torch.randint(2, (1,), generator=g))
        texts.append(f"move red block to the {'right' if right else 'left'} of blue block")
        first[i, 0, 0, 0] = 1.0 if right else -1.0
    return {"first": first, "future": torch.zeros(n, 3, 2, 8, 8), "texts": texts}


class ReadsTheRelation:
    """A stand-in world model whose error is 0.5 when its conditions name the clip's true direction and
    1.0 otherwise (a wrong direction, or no language at all): it reads the relation and nothing else."""

    def __init__(self, composition: str):
        from lerobot_robodreamer.diffusion import make_scheduler

        self.scheduler, self.composition, self.scales = make_scheduler(30), composition, set()

    def conditions_for(self, instruction: str, components: list[str]) -> list[str]:
        return [instruction] if self.composition == "monolithic" else list(components)

    def diffused_shape(self, video_shape):
        return tuple(video_shape)  # a pixel world model diffuses the frames themselves

    def denoising_error(self, future, first, conditions, noise, timesteps, guidance_scale=1.0):
        assert noise.shape == future.shape and timesteps.shape == (len(conditions),)
        self.scales.add(guidance_scale)
        out = []
        for i, row in enumerate(conditions):
            truth = "right" if first[i, 0, 0, 0] > 0 else "left"
            out.append(0.5 if any(c is not None and f"the {truth} of" in c for c in row) else 1.0)
        return torch.tensor(out)


@pytest.mark.parametrize("composition", ["compositional", "monolithic"])
def test_gaps_measure_exactly_what_the_model_reads(probe, composition):
    model = ReadsTheRelation(composition)
    result = probe.probe_world_model(model, direction_clips(40, seed=0), seed=0, guidance_scale=3.0)
    assert model.scales == {3.0} and result["guidance_scale"] == 3.0  # every error at the asked scale
    gaps = result["gaps"]
    assert result["true_error"] == 0.5
    assert gaps["instruction"]["gap"] == pytest.approx(0.5)  # another clip's instruction: the other direction
    assert gaps["instruction"]["relative"] == pytest.approx(1.0) and gaps["instruction"]["ci95_relative"] == pytest.approx(0.0)
    assert gaps["none"]["gap"] == pytest.approx(0.5)  # no language: it cannot read the direction
    assert gaps["object"]["gap"] == 0.0 and gaps["reference"]["gap"] == 0.0  # colours are not read
    assert gaps["reference"]["n"] == 40
    thirds = gaps["none"]["by_noise"]
    assert set(thirds) == {"low", "mid", "high"} and sum(v["n"] for v in thirds.values()) == 40


def test_whole_sentence_replaces_the_components_of_a_composed_model(probe):
    seen = []

    class Recorder(ReadsTheRelation):
        def denoising_error(self, future, first, conditions, noise, timesteps, guidance_scale=1.0):
            seen.extend(conditions)
            return super().denoising_error(future, first, conditions, noise, timesteps, guidance_scale)

    from lerobot_robodreamer.language import parse_instruction

    clips = direction_clips(4, seed=0)
    probe.probe_world_model(Recorder("compositional"), clips, seed=0)
    assert parse_instruction(clips["texts"][0]) in seen and len(seen[0]) == 2  # [verb phrase, relation phrase]
    seen.clear()
    result = probe.probe_world_model(Recorder("compositional"), clips, seed=0, whole_sentence=True)
    assert result["whole_sentence"] and all(len(row) == 1 for row in seen) and [clips["texts"][0]] in seen


def test_language_blind_model_has_zero_text_gaps(probe):
    """A real world model whose text encoder gives every string the same tokens cannot tell instructions
    apart: with the noise and diffusion steps paired, the text counterfactuals' gaps are exactly zero, while
    the null condition (another token) is not."""
    from lerobot_robodreamer.ema import ExponentialMovingAverage

    clips = direction_clips(16, seed=1)
    blind = tiny_world_model()
    constant = torch.randn(1, 1, 32)
    blind.denoiser.text_encoder.forward = lambda texts: (constant.expand(len(texts), 1, 32), torch.ones(len(texts), 1, dtype=torch.bool))
    for name, param in blind.denoiser.unet.named_parameters():  # the zero-initialised layers made random, so that
        if name.endswith("spatial.weight"):                       # every input reaches the output
            torch.nn.init.normal_(param, std=0.1)
    blind.ema = ExponentialMovingAverage(blind.denoiser, 0.9)  # the probe reads the EMA weights
    result = probe.probe_world_model(blind, clips, seed=0)
    for kind in ("object", "reference", "instruction"):
        assert result["gaps"][kind]["gap"] == 0.0
    assert result["gaps"]["none"]["gap"] != 0.0


def goal_clips(n: int, seed: int) -> dict:
    """Clips of n episodes whose plan ends on their own (random) goal image; the current frame is blank."""
    g = torch.Generator().manual_seed(seed)
    goal = torch.rand(n, 3, 8, 8, generator=g)
    future = torch.zeros(n, 3, 2, 8, 8)
    future[:, :, -1] = goal
    return {"first": torch.zeros(n, 3, 8, 8), "future": future, "goal": goal, "episode": torch.arange(n),
            "texts": ["move red block near blue block"] * n}


class ReadsTheGoal(ReadsTheRelation):
    """Error 0.5 when a goal-image condition carries the clip's own goal (its plan's last frame), else 1.0."""

    goal_modalities = ("goal_image",)

    def denoising_error(self, future, first, conditions, noise, timesteps, goals=None, guidance_scale=1.0):
        from lerobot_robodreamer.conditioning import GoalRef

        out = []
        for i, row in enumerate(conditions):
            refs = [c for c in row if isinstance(c, GoalRef)]
            own = any(torch.equal(goals[c.modality][c.row], future[i, :, -1]) for c in refs)
            out.append(0.5 if own else 1.0)
        return torch.tensor(out)


def test_goal_image_gaps_measure_whether_the_goal_is_read(probe):
    clips = goal_clips(12, seed=0)
    result = probe.probe_goal(ReadsTheGoal("compositional"), clips, seed=0, batch_size=5)  # rows index a batch
    gaps = result["gaps"]
    assert result["true_error"] == 0.5 and result["condition"] == "goal_image"
    for kind in ("goal_current", "goal_other", "language", "none"):  # each removes the clip's own goal
        assert gaps[kind]["gap"] == pytest.approx(0.5), kind
    assert gaps["language_and_goal"]["gap"] == 0.0  # the goal is still there
    others = probe.other_episode_rows(torch.tensor([0, 0, 1, 2]), seed=0)
    assert all(int(o) in ({2, 3} if i < 2 else {0, 1, 2, 3} - {i}) for i, o in enumerate(others))
    with pytest.raises(ValueError, match="at least two episodes"):
        probe.other_episode_rows(torch.tensor([4, 4]), seed=0)
    with pytest.raises(ValueError, match="goal_image component"):
        probe.probe_goal(ReadsTheRelation("compositional"), clips, seed=0)



class ReadsTheSketch(ReadsTheGoal):
    goal_modalities = ("goal_sketch",)


def test_goal_sketch_gaps_use_the_sketches_not_the_goal_frames(probe):
    """The sketch probe scores the clips' sketches (its own goal, the current frame's, another episode's)."""
    clips = goal_clips(12, seed=0)
    with pytest.raises(ValueError, match="add_goal_sketches"):
        probe.probe_goal(ReadsTheSketch("compositional"), clips, seed=0, modality="goal_sketch")
    clips = {**clips, "goal_sketch": clips["goal"], "current_sketch": torch.zeros_like(clips["goal"]),
             "goal": torch.rand(12, 3, 8, 8)}  # the frames no longer match: a probe reading them would see no goal
    result = probe.probe_goal(ReadsTheSketch("compositional"), clips, seed=0, batch_size=5, modality="goal_sketch")
    assert result["true_error"] == 0.5 and result["condition"] == "goal_sketch"
    for kind in ("goal_current", "goal_other", "language", "none"):
        assert result["gaps"][kind]["gap"] == pytest.approx(0.5), kind
    assert result["gaps"]["language_and_goal"]["gap"] == 0.0
    # the input change is the sketches' (goal against the all-zero current sketch), not the frames'
    assert result["input_change_l1"]["goal_current"] == pytest.approx(clips["goal_sketch"].abs().mean().item())
    assert result["input_change_l1"]["goal_other"] > 0
    with pytest.raises(ValueError, match="goal_sketch component"):  # a model trained without sketches
        probe.probe_goal(ReadsTheGoal("compositional"), clips, seed=0, modality="goal_sketch")


def test_goal_sketches_are_made_from_the_native_frames_of_goal_and_current_rows(probe, synthetic_dataset):
    """add_goal_sketches hands the policy's goal pre-processing the stored-resolution frames in [0, 1] of each
    clip's goal row and current row, as training does (Canny before the resize)."""
    assert probe.native_resolution(synthetic_dataset) == 32
    native = torch.rand(40, 3, 16, 16) * 2 - 1
    clips = {"start": torch.tensor([3, 7]), "goal_row": torch.tensor([20, 39])}
    seen = []

    def to_inputs(images):
        seen.append(images)
        return {"goal_image": images, "goal_sketch": images[:, :1] * 10}

    out = probe.add_goal_sketches(clips, native, to_inputs)
    torch.testing.assert_close(seen[0], (native[[20, 39]] + 1) / 2)
    torch.testing.assert_close(out["goal_sketch"], (native[[20, 39]][:, :1] + 1) / 2 * 10)
    torch.testing.assert_close(out["current_sketch"], (native[[3, 7]][:, :1] + 1) / 2 * 10)
    assert set(out) == {"start", "goal_row", "goal_sketch", "current_sketch"}


def test_goal_token_stats_see_a_goal_that_does_not_vary(probe):
    """The same goal image for every clip has zero spread; different ones do not; the null token's RMS is its own."""
    from lerobot_robodreamer.image_conditioning import make_goal_encoder
    from lerobot_robodreamer.text_encoding import make_text_encoder
    from lerobot_robodreamer.video_unet import VideoUNetConfig
    from lerobot_robodreamer.world_model import VideoWorldModel

    torch.manual_seed(0)
    cfg = VideoUNetConfig(channels=(16, 32), attention_levels=(False, True), cond_dim=32, norm_groups=4)
    model = VideoWorldModel(cfg, make_text_encoder("hashed", 32, None, 512, 16), num_train_timesteps=50,
                            goal_encoder=make_goal_encoder("conv", ("goal_image",), 32, 8, channels=(8,)),
                            goal_modalities=("goal_image",))
    clips = goal_clips(6, seed=0)
    clips["texts"] = [f"move {c} block near blue block" for c in ("red", "green", "yellow")] * 2
    varied = probe.goal_token_stats(model, clips, n=4)
    assert varied["clips"] == 4 and varied["goal_spread"] > 0 and varied["text_spread"] > 0
    assert varied["null_rms"] == pytest.approx(model.ema.shadow("null_token").pow(2).mean().sqrt().item())
    clips["goal"] = clips["goal"][:1].expand(6, -1, -1, -1)  # one goal image for all
    same = probe.goal_token_stats(model, clips, n=4)
    assert same["goal_spread"] == pytest.approx(0.0, abs=1e-6) and same["goal_rms"] > 0


def test_paired_noise_is_shared_by_both_probes(probe):
    clips = goal_clips(5, seed=0)
    model = ReadsTheGoal("compositional")
    noise, t = probe.paired_noise(model, clips, seed=3)
    again, t_again = probe.paired_noise(model, clips, seed=3)
    assert noise.shape == clips["future"].shape and t.shape == (5,) and (t < 30).all()
    torch.testing.assert_close(noise, again)
    torch.testing.assert_close(t, t_again)
    assert not torch.equal(probe.paired_noise(model, clips, seed=4)[0], noise)
