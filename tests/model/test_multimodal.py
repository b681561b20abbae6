"""Multimodal composition (paper section 4.3): eq. 6 at sampling, eq. 7 in training, every modality subset."""

import random

import pytest
import torch

from lerobot_robodreamer.conditioning import ConditionSampling, GoalRef, average_by_group, encode_condition_table
from lerobot_robodreamer.diffusion import VideoSampler, make_scheduler
from lerobot_robodreamer.image_conditioning import make_goal_encoder
from lerobot_robodreamer.perceiver import PerceiverResampler
from lerobot_robodreamer.text_encoding import HashedWordTextEncoder
from lerobot_robodreamer.video_unet import VideoUNetConfig
from lerobot_robodreamer.world_model import VideoWorldModel

INSTRUCTIONS = ["move red block near blue block", "pick red block"]
COMPONENTS = [["move red block", "near blue block"], ["pick red block"]]
BOTH = ("goal_image", "goal_sketch")


def test_eq6_weights_through_the_sampler_slot_layout():
    """Known scores per condition -> eps_u + w * sum_j (eps_j - eps_u) / (N + K), per sample."""
    model = make_model(goal_modalities=BOTH)
    layout = model.sampling_conditions(INSTRUCTIONS, COMPONENTS, BOTH)
    assert layout[0] == [None, "move red block", "near blue block", GoalRef("goal_image", 0), GoalRef("goal_sketch", 0)]
    assert layout[1] == [None, "pick red block", GoalRef("goal_image", 1), GoalRef("goal_sketch", 1)]
    # Every condition's token carries its score; the fake network returns the first token's value.
    text_scores = {"move red block": 2.0, "near blue block": 4.0, "pick red block": 10.0}
    goal_scores = {"goal_image": torch.tensor([6.0, 20.0]), "goal_sketch": torch.tensor([8.0, 30.0])}
    text_fn = lambda strings: (torch.tensor([text_scores[s] for s in strings]).view(-1, 1, 1).expand(-1, 2, 3).clone(),
                               torch.ones(len(strings), 2, dtype=torch.bool))
    goal_fn = lambda images, modality: (images[:, :1, :1, :3].reshape(-1, 1, 3), torch.ones(len(images), 1, dtype=torch.bool))
    goals = {m: v.view(2, 1, 1, 1).expand(2, 3, 4, 4) for m, v in goal_scores.items()}
    null = torch.full((1, 3), 1.0)  # eps_uncond = 1
    tokens, token_mask = encode_condition_table(layout, null, text_fn, goal_fn, goals)
    assert tokens.shape == (2, 5, 2, 3)
    component_mask = torch.tensor([[True, True, True, True], [True, True, True, False]])
    fake = lambda x, t, first, tok, mask: tok[:, 0, 0].view(-1, 1, 1, 1, 1).expand_as(x)  # noqa: E731
    sampler = VideoSampler(make_scheduler(10), num_inference_steps=1, guidance_scale=3.0)
    x = torch.zeros(2, 3, 2, 4, 4)
    for batched in (True, False):
        out = sampler.guided_prediction(fake, x, torch.tensor(5), torch.zeros(2, 3, 4, 4), tokens, token_mask,
                                        component_mask, batched=batched)
        # sample 0: N=2, K=2 -> 1 + 3 * ((2-1) + (4-1) + (6-1) + (8-1)) / 4; sample 1: N=1, K=2
        assert out[0].unique().tolist() == [pytest.approx(1 + 3 * (1 + 3 + 5 + 7) / 4)]
        assert out[1].unique().tolist() == [pytest.approx(1 + 3 * (9 + 19 + 29) / 3)]


def test_eq7_averages_each_group_then_the_groups():
    pred = torch.tensor([1.0, 3.0, 10.0, 5.0, 7.0, 4.0]).view(6, 1)
    owner = torch.tensor([0, 0, 0, 1, 1, 2])
    is_goal = torch.tensor([False, False, True, True, True, False])
    out = average_by_group(pred, owner, is_goal, 3).view(-1).tolist()
    # sample 0: 1/2 * mean(1, 3) + 1/2 * 10 (the 1/(2M) of eq. 7); goals only: mean(5, 7); language only: 4
    assert out == [pytest.approx(0.5 * 2 + 0.5 * 10), 6.0, 4.0]
    lang = torch.zeros(6, dtype=torch.bool)
    assert average_by_group(pred, owner, lang, 3).view(-1).tolist() == [pytest.approx(14 / 3), 6.0, 4.0]


def test_training_subsets_cover_every_combination_and_language_only_draws_are_unchanged():
    sampling = ConditionSampling(whole_instruction_prob=0.0, condition_dropout_prob=0.1)
    rng = random.Random(0)
    kinds = set()
    for _ in range(600):
        picked = sampling.sample(INSTRUCTIONS[0], COMPONENTS[0], rng, BOTH, row=3)
        kinds.add((any(isinstance(c, str) for c in picked), *(GoalRef(m, 3) in picked for m in BOTH), picked == [None]))
    for language in (True, False):
        for image in (True, False):
            for sketch in (True, False):
                if language or image or sketch:
                    assert (language, image, sketch, False) in kinds
    assert (False, False, False, True) in kinds  # the null condition
    # Without goal modalities the random stream is exactly the old hybrid objective's.
    a, b = random.Random(5), random.Random(5)
    old = ConditionSampling()
    assert [old.sample(INSTRUCTIONS[0], COMPONENTS[0], a) for _ in range(50)] == \
           [old.sample(INSTRUCTIONS[0], COMPONENTS[0], b, ()) for _ in range(50)]


def make_model(perceiver: bool = True, **kw) -> VideoWorldModel:
    torch.manual_seed(0)
    unet = VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4,
                           goal_channels=kw.pop("goal_channels", 0))
    modalities = kw.pop("goal_modalities", BOTH)
    model = VideoWorldModel(
        unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8),
        goal_encoder=make_goal_encoder("conv", modalities, 16, 8, channels=(8,)),
        perceiver=PerceiverResampler(16, num_latents=3, num_layers=1) if perceiver else None,
        goal_modalities=modalities, **kw,
    )
    with torch.no_grad():  # undo the zero-initialised outputs so that the conditions matter (and get gradients)
        for p in model.denoiser.parameters():
            if torch.count_nonzero(p) == 0:
                p.normal_(std=0.05)
    model.ema.decay = 0.0
    model.update_ema()  # EMA = the randomised weights
    return model


def batch(seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    first = torch.rand(2, 3, 8, 8, generator=g) * 2 - 1
    future = torch.rand(2, 3, 2, 8, 8, generator=g) * 2 - 1
    goals = {m: torch.rand(2, 3, 8, 8, generator=g) * 2 - 1 for m in BOTH}
    return first, future, goals


SUBSETS = {
    "language": (True, ()),
    "language+goal_image": (True, ("goal_image",)),
    "language+goal_sketch": (True, ("goal_sketch",)),
    "all_three": (True, BOTH),
    "goal_image_only": (False, ("goal_image",)),
}


@pytest.mark.parametrize("subset", list(SUBSETS))
def test_every_modality_subset_trains_and_samples(subset):
    use_language, modalities = SUBSETS[subset]
    model = make_model()
    first, future, goals = batch()
    chosen = [[*(COMPONENTS[b] if use_language else []), *(GoalRef(m, b) for m in modalities)] for b in range(2)]
    loss, info = model.loss(future, first, INSTRUCTIONS, COMPONENTS, goals=goals, chosen=chosen,
                            generator=torch.Generator().manual_seed(0))
    assert torch.isfinite(loss)
    loss.backward()
    enc_grad = model.denoiser.goal_encoder.backbone.net[0].weight.grad
    assert (enc_grad is not None and enc_grad.abs().sum() > 0) == bool(modalities)
    assert model.denoiser.perceiver.latents.grad.abs().sum() > 0
    given = {m: goals[m] for m in modalities}
    plan = model.sample(first, INSTRUCTIONS, COMPONENTS, 2, 2, 3.0, generator=torch.Generator().manual_seed(0),
                        goals=given or None, use_language=use_language)
    assert plan.shape == (2, 3, 2, 8, 8) and torch.isfinite(plan).all()


def test_goal_components_change_the_plan_in_one_forward_pass_per_step(monkeypatch):
    model = make_model(perceiver=False)
    first, _, goals = batch()
    calls = []
    unet_forward = model.denoiser.unet.forward
    monkeypatch.setattr(model.denoiser.unet, "forward", lambda *a, **k: (calls.append(a[0].shape[0]), unet_forward(*a, **k))[1])
    run = lambda **kw: model.sample(first, INSTRUCTIONS, COMPONENTS, 2, 3, 3.0, use_ema=False,  # noqa: E731
                                    noise=torch.ones(2, 3, 2, 8, 8), **kw)
    language = run()
    assert calls == [2 * 3] * 3  # batch 2 x slots [null, l_1, l_2]: one pass per DDIM step
    calls.clear()
    with_goals = run(goals=goals)
    assert calls == [2 * 5] * 3  # slots [null, l_1, l_2, m_1, m_2], still one pass per step
    assert not torch.allclose(language, with_goals)
    with pytest.raises(ValueError, match="at least one condition"):
        run(use_language=False)


def test_goal_channels_carry_a_goal_only_into_its_own_conditions_pass():
    """goal_channels: a goal slot's U-Net pass gets its image on the input channels; the null and language
    passes get zeros, in training, in the probe's denoising error and in both sampler layouts."""
    model = make_model(perceiver=False, goal_channels=3)
    first, future, goals = batch()
    other = {m: torch.flip(g, dims=[-1]) for m, g in goals.items()}
    model.denoiser.goal_encoder.forward = lambda images, modality: (  # constant goal tokens: only the channels differ
        torch.ones(len(images), 2, 16), torch.ones(len(images), 2, dtype=torch.bool))
    noise, t = torch.randn(future.shape, generator=torch.Generator().manual_seed(1)), torch.tensor([3, 7])
    err = lambda conds, g: model.denoising_error(future, first, conds, noise, t, goals=g)  # noqa: E731
    language = [COMPONENTS[0], COMPONENTS[1]]
    torch.testing.assert_close(err(language, goals), err(language, other))  # language passes never see a goal
    image = [[GoalRef("goal_image", 0)], [GoalRef("goal_image", 1)]]
    assert not torch.allclose(err(image, goals), err(image, other))  # a goal pass does
    sketch = [[GoalRef("goal_sketch", 0)], [GoalRef("goal_sketch", 1)]]
    assert not torch.allclose(err(image, goals), err(sketch, goals))  # each slot gets its own modality's image
    slots = model.goal_channel_inputs([[None, "pick red block", GoalRef("goal_sketch", 1)], [None]], goals, first)
    assert slots.shape == (2, 3, 3, 8, 8) and slots[:, :2].abs().sum() == 0 and slots[1].abs().sum() == 0
    torch.testing.assert_close(slots[0, 2], goals["goal_sketch"][1])
    run = lambda **kw: model.sample(first, INSTRUCTIONS, COMPONENTS, 2, 2, 3.0, goals=goals,  # noqa: E731
                                    noise=torch.ones(2, 3, 2, 8, 8), **kw)
    torch.testing.assert_close(run(batched=True), run(batched=False))
    assert not torch.allclose(run(), model.sample(first, INSTRUCTIONS, COMPONENTS, 2, 2, 3.0, goals=other,
                                                  noise=torch.ones(2, 3, 2, 8, 8)))
    with pytest.raises(ValueError, match="need goal_modalities"):
        VideoWorldModel(VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4,
                                        goal_channels=3), HashedWordTextEncoder(16, vocab_size=256, max_tokens=8))
