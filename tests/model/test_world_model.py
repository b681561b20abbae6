import random

import pytest
import torch

from lerobot_robodreamer.text_encoding import HashedWordTextEncoder
from lerobot_robodreamer.video_unet import VideoUNetConfig
from lerobot_robodreamer.world_model import VideoWorldModel

INSTRUCTIONS = ["move red block near blue block", "pick red block"]
COMPONENTS = [["move red block", "near blue block"], ["pick red block"]]


def make_model(**kw) -> VideoWorldModel:
    torch.manual_seed(0)
    unet = VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4)
    return VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8), **kw)


def test_hybrid_objective_picks_subsets_of_the_components():
    model = make_model(whole_instruction_prob=0.0, condition_dropout_prob=0.0)
    rng = random.Random(0)
    seen = {tuple(sorted(model.sample_training_conditions(INSTRUCTIONS[0], COMPONENTS[0], rng))) for _ in range(100)}
    assert seen == {("move red block",), ("near blue block",), ("move red block", "near blue block")}


def test_hybrid_objective_uses_whole_sentence_and_null_at_their_rates():
    model = make_model(whole_instruction_prob=0.5, condition_dropout_prob=0.2)
    rng = random.Random(1)
    picks = [model.sample_training_conditions(INSTRUCTIONS[0], COMPONENTS[0], rng) for _ in range(4000)]
    null = sum(p == [None] for p in picks) / len(picks)
    whole = sum(p == [INSTRUCTIONS[0]] for p in picks) / len(picks)
    assert null == pytest.approx(0.2, abs=0.03)
    assert whole == pytest.approx(0.8 * 0.5, abs=0.03)


def test_one_component_objective_trains_each_component_alone_in_one_pass_per_clip():
    model = make_model(whole_instruction_prob=0.0, condition_dropout_prob=0.0, max_training_components=1)
    rng = random.Random(0)
    seen = {tuple(model.sample_training_conditions(INSTRUCTIONS[0], COMPONENTS[0], rng)) for _ in range(100)}
    assert seen == {("move red block",), ("near blue block",)}  # both, but never together
    g = torch.Generator().manual_seed(0)
    first = torch.rand(2, 3, 8, 8, generator=g) * 2 - 1
    future = first[:, :, None].repeat(1, 1, 2, 1, 1)
    _, info = model.loss(future, first, INSTRUCTIONS, COMPONENTS, generator=g, rng=random.Random(3))
    assert info["conditions_per_sample"] == 1.0
    _, info = make_model(whole_instruction_prob=0.0, condition_dropout_prob=0.0).loss(
        future, first, INSTRUCTIONS, COMPONENTS, generator=g, rng=random.Random(3))
    assert info["conditions_per_sample"] > 1.0  # the paper's objective: some clips draw both components
    with pytest.raises(ValueError, match="max_components"):
        make_model(max_training_components=-1)


def test_monolithic_baseline_conditions_on_the_sentence_only():
    model = make_model(composition="monolithic", condition_dropout_prob=0.0)
    rng = random.Random(0)
    assert all(model.sample_training_conditions(INSTRUCTIONS[0], COMPONENTS[0], rng) == [INSTRUCTIONS[0]] for _ in range(50))
    assert model.conditions_for(INSTRUCTIONS[0], COMPONENTS[0]) == [INSTRUCTIONS[0]]
    assert make_model().conditions_for(INSTRUCTIONS[0], COMPONENTS[0]) == COMPONENTS[0]



def test_compose_whole_instruction_adds_the_sentence_as_one_more_expert():
    model = make_model(compose_whole_instruction=True)
    assert model.conditions_for(INSTRUCTIONS[0], COMPONENTS[0]) == [*COMPONENTS[0], INSTRUCTIONS[0]]
    # a one-component instruction is its own sentence: composing it twice would only double its weight
    assert model.conditions_for("pick red block", ["pick red block"]) == ["pick red block"]
    assert make_model(composition="monolithic", compose_whole_instruction=True).conditions_for(
        INSTRUCTIONS[0], COMPONENTS[0]) == [INSTRUCTIONS[0]]

def test_component_weights_reweigh_the_experts_by_position():
    model = make_model(component_weights=(1.0, 3.0))
    conditions = model.sampling_conditions(INSTRUCTIONS, COMPONENTS)
    weights = model.sampling_weights(conditions, 2, "cpu")
    torch.testing.assert_close(weights, torch.tensor([[0.25, 0.75], [1.0, 0.0]]))  # a one-component row keeps it all
    assert make_model().sampling_weights(conditions, 2, "cpu") is None  # the paper's equal 1/N
    first = torch.rand(2, 3, 8, 8, generator=torch.Generator().manual_seed(0)) * 2 - 1
    noise = torch.randn(2, 3, 2, 8, 8, generator=torch.Generator().manual_seed(1))

    def plan(model):
        torch.manual_seed(2)
        with torch.no_grad():  # an untrained U-Net's zero output layer reads no condition: perturb it alike
            for p in model.parameters():
                p.add_(0.2 * torch.randn_like(p))
        return model.sample(first, INSTRUCTIONS, COMPONENTS, 2, 2, 3.0, noise=noise, use_ema=False)

    equal, reweighed = plan(make_model()), plan(model)
    torch.testing.assert_close(plan(make_model(component_weights=(2.0, 2.0))), equal)  # relative weights
    assert not torch.allclose(reweighed[0], equal[0])  # the two-component row changes
    torch.testing.assert_close(reweighed[1], equal[1])  # the one-component row does not
    with pytest.raises(ValueError, match="component_weights"):
        make_model(component_weights=(1.0, 0.0))


def test_null_condition_is_learned_not_an_empty_string():
    model = make_model()
    tokens, mask = model.encode_conditions([[None, "pick red block"]])
    torch.testing.assert_close(tokens[0, 0, 0], model.denoiser.null_token[0])
    assert mask[0, 0].tolist() == [True] + [False] * (mask.shape[-1] - 1)
    assert model.denoiser.null_token.requires_grad


def test_training_reduces_the_loss_on_a_fixed_batch():
    model = make_model(condition_dropout_prob=0.0)
    g = torch.Generator().manual_seed(0)
    first = torch.rand(2, 3, 8, 8, generator=g) * 2 - 1
    future = (first[:, :, None] + 0.3 * torch.randn(2, 3, 2, 8, 8, generator=g)).clamp(-1, 1)
    opt = torch.optim.Adam(model.denoiser.parameters(), lr=3e-3)

    def loss_at(seed):
        return model.loss(future, first, INSTRUCTIONS, COMPONENTS, generator=torch.Generator().manual_seed(seed),
                          rng=random.Random(seed))[0]

    with torch.no_grad():
        before = sum(loss_at(s).item() for s in range(8))
    for step in range(60):
        opt.zero_grad()
        loss_at(100 + step).backward()
        opt.step()
    with torch.no_grad():
        after = sum(loss_at(s).item() for s in range(8))
    assert after < 0.7 * before


def test_ema_tracks_the_weights_and_sampling_reads_it():
    model = make_model(ema_decay=0.5)
    with torch.no_grad():
        for p in model.denoiser.parameters():
            p.add_(1.0)
    model.update_ema()  # warm-up: the first update uses decay min(0.5, 1/10)
    name, param = next(iter(model.denoiser.named_parameters()))
    torch.testing.assert_close(model.ema.shadow(name), param - 0.1)
    first = torch.zeros(1, 3, 8, 8)
    args = (first, INSTRUCTIONS[:1], COMPONENTS[:1], 2, 2, 2.0)
    ema_plan = model.sample(*args, generator=torch.Generator().manual_seed(0), use_ema=True)
    raw_plan = model.sample(*args, generator=torch.Generator().manual_seed(0), use_ema=False)
    assert ema_plan.shape == (1, 3, 2, 8, 8)
    assert not torch.allclose(ema_plan, raw_plan)
    for _ in range(30):
        model.update_ema()
    assert model.ema.current_decay() == 0.5  # warmed up: the configured decay


def test_residual_target_round_trips():
    model = make_model(diffuse_residual=True)
    first = torch.rand(2, 3, 8, 8) * 2 - 1
    future = torch.rand(2, 3, 3, 8, 8) * 2 - 1
    torch.testing.assert_close(model.from_target(model.to_target(future, first), first), future)


def test_denoising_error_is_the_training_loss_per_sample_with_given_conditions():
    """`denoising_error` (the grounding probe's measure) is the objective `loss` computes, per sample and
    unweighted, for the same conditions, noise and diffusion steps; the EMA path reads the averaged weights."""
    model = make_model(min_snr_gamma=0.0)  # weight 1: the loss is the plain mean over samples
    torch.nn.init.normal_(model.denoiser.unet.out_conv.spatial.weight, std=0.1)  # non-zero predictions
    future, first = torch.rand(3, 3, 2, 16, 16) * 2 - 1, torch.rand(3, 3, 16, 16) * 2 - 1
    chosen = [["move red block", "near blue block"], [None], ["pick green block"]]
    g = torch.Generator().manual_seed(4)
    noise = torch.randn(future.shape, generator=g)
    t = torch.randint(0, model.scheduler.config.num_train_timesteps, (3,), generator=g)
    loss, _ = model.loss(future, first, ["", "", ""], [[], [], []], generator=torch.Generator().manual_seed(4),
                         rng=random.Random(0), chosen=chosen)
    errors = model.denoising_error(future, first, chosen, noise, t, use_ema=False)
    assert errors.shape == (3,)
    torch.testing.assert_close(errors.mean(), loss.detach())
    # the EMA shadow still holds the zero-initialised output layer: its prediction is 0, so the error is |v|^2
    from lerobot_robodreamer.diffusion import training_target

    v = training_target(model.scheduler, model.to_target(future, first), noise, t)
    torch.testing.assert_close(model.denoising_error(future, first, chosen, noise, t), v.pow(2).flatten(1).mean(1))
    # guidance: w = 0 is the null condition's prediction, w = 1 the composed one
    null = model.denoising_error(future, first, [[None]] * 3, noise, t, use_ema=False)
    torch.testing.assert_close(model.denoising_error(future, first, chosen, noise, t, use_ema=False, guidance_scale=0.0), null)
    guided = model.denoising_error(future, first, chosen, noise, t, use_ema=False, guidance_scale=3.0)
    assert not torch.allclose(guided[[0, 2]], errors[[0, 2]])  # rows with language move away from w = 1
    torch.testing.assert_close(guided[1], null[1])  # a null-only row is the same at every scale


def test_motion_weights_favour_what_changes_and_keep_the_loss_scale():
    from lerobot_robodreamer.world_model import motion_weights

    first = torch.zeros(2, 3, 8, 8)
    future = torch.zeros(2, 3, 4, 8, 8)
    future[0, :, :, 2:4, 2:4] = 1.0  # sample 0: a block appears in one corner of every frame
    future[1, :, 1:, 5, 5] = -0.5  # sample 1: one pixel changes from frame 1 on
    weights = motion_weights(future, first, strength=2.0)
    assert weights.shape == (2, 1, 4, 8, 8)
    torch.testing.assert_close(weights.flatten(1).mean(1), torch.ones(2))  # the loss keeps its size per sample
    assert weights[0, 0, 0, 2, 2] > 3 * weights[0, 0, 0, 6, 6]  # the changing corner outweighs the still table
    assert weights[1, 0, 1, 5, 5] > weights[1, 0, 0, 5, 5]  # before the change, that pixel is table too
    still = motion_weights(torch.zeros(1, 3, 2, 4, 4), torch.zeros(1, 3, 4, 4), strength=2.0)
    torch.testing.assert_close(still, torch.ones_like(still))  # nothing moves: the paper's unweighted loss


def test_motion_loss_weight_zero_is_the_papers_loss_and_a_negative_one_is_refused():
    future, first = torch.rand(2, 3, 2, 16, 16) * 2 - 1, torch.rand(2, 3, 16, 16) * 2 - 1
    chosen = [["move red block"], ["pick red block"]]

    def loss_of(model):
        torch.nn.init.normal_(model.denoiser.unet.out_conv.spatial.weight, std=0.1)
        return model.loss(future, first, ["", ""], [[], []], generator=torch.Generator().manual_seed(1),
                          rng=random.Random(0), chosen=chosen)[0]

    plain = loss_of(make_model())  # make_model seeds torch, so the three models and their output layers are equal
    weighted = loss_of(make_model(motion_loss_weight=2.0))
    torch.testing.assert_close(loss_of(make_model(motion_loss_weight=0.0)), plain)
    assert not torch.allclose(weighted, plain)
    with pytest.raises(ValueError, match="motion_loss_weight must be >= 0"):
        make_model(motion_loss_weight=-1.0)
