import random

import pytest
import torch

from lerobot_robodreamer.conditioning import GoalRef
from lerobot_robodreamer.grounding import (
    GroundingMap,
    change_map,
    condition_role,
    departure_and_arrival_maps,
    map_agreement,
    role_target,
)
from lerobot_robodreamer.text_encoding import HashedWordTextEncoder
from lerobot_robodreamer.video_unet import VideoUNetConfig
from lerobot_robodreamer.world_model import VideoWorldModel

INSTRUCTION = "move red block near blue block"
COMPONENTS = ["move red block", "near blue block"]


def make_model(channels: int = 2, **kw) -> VideoWorldModel:
    torch.manual_seed(0)
    unet = VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4,
                           grounding_channels=channels)
    grounding = GroundingMap(16, channels, width=8) if channels else None
    return VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8), grounding=grounding, **kw)


def test_change_map_marks_the_cell_that_changes():
    first = torch.zeros(2, 3, 8, 8)
    future = first[:, :, None].repeat(1, 1, 3, 1, 1)
    future[0, :, -1, 0:2, 6:8] = 1.0  # sample 0: the top-right 2 x 2 pixels change in the last frame
    future[1, :, :, 4:8, 0:4] = 0.5  # sample 1: the bottom-left quarter changes in every frame
    maps = change_map(future, first, 4)
    assert maps.shape == (2, 1, 4, 4)
    assert maps[0, 0, 0, 3] == 1 and maps[0].sum() == 1  # one cell, scaled to 1
    assert maps[1, 0, 2:, :2].eq(1).all() and maps[1, 0, :2].eq(0).all() and maps[1, 0, :, 2:].eq(0).all()
    assert change_map(first[:, :, None].repeat(1, 1, 2, 1, 1), first, 4).eq(0).all()  # no change: all zero, no NaN


def test_grounding_map_reaches_the_unet_grid_and_depends_on_the_words():
    torch.manual_seed(0)
    net = GroundingMap(cond_dim=16, channels=3, width=8, downsampling=4)
    frame = torch.rand(2, 3, 32, 32) * 2 - 1
    red, blue = torch.randn(1, 4, 16).expand(2, -1, -1), torch.randn(1, 4, 16).expand(2, -1, -1)
    mask = torch.ones(2, 4, dtype=torch.bool)
    out = net(frame, red, mask)
    assert out.shape == (2, 3, 8, 8)
    assert not torch.allclose(out, net(frame, blue, mask))
    # masked-out tokens are not read
    noisy = red.clone()
    noisy[:, 3] = 100.0
    mask[:, 3] = False
    torch.testing.assert_close(net(frame, noisy, mask), net(frame, red[:, :3], mask[:, :3]))


@pytest.mark.parametrize("downsampling", [0, 3, 6])
def test_grounding_map_needs_a_power_of_two(downsampling):
    with pytest.raises(ValueError, match="power of two"):
        GroundingMap(16, 2, downsampling=downsampling)


def test_world_model_checks_that_the_unet_has_the_grounding_channels():
    unet = VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4)
    with pytest.raises(ValueError, match="grounding_channels"):
        VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256), grounding=GroundingMap(16, 2))


def test_maps_are_zero_for_the_null_and_goal_slots_and_per_slot_for_language():
    model = make_model()
    frame = torch.rand(2, 3, 8, 8) * 2 - 1
    rows = [[None, "move red block", "near blue block"], [None, GoalRef("goal_image", 1)]]
    tokens, mask = torch.randn(2, 3, 4, 16), torch.ones(2, 3, 4, dtype=torch.bool)  # any tokens: the layout decides
    maps = model.grounding_maps(rows, tokens, mask, frame)
    assert maps.shape == (2, 3, 2, 8, 8)
    assert maps[0, 0].eq(0).all() and maps[1].eq(0).all()  # null, goal and padding slots carry no map
    assert maps[0, 1].abs().sum() > 0 and not torch.allclose(maps[0, 1], maps[0, 2])
    assert make_model(channels=0).grounding_maps(rows, tokens, mask, frame) is None


def test_loss_adds_the_weighted_change_map_target_and_trains_the_grounding_network():
    first = torch.rand(2, 3, 8, 8) * 2 - 1
    future = first[:, :, None].repeat(1, 1, 2, 1, 1)
    future[:, :, :, :4, :4] = 1.0
    chosen = [["move red block"], ["near blue block"]]
    g = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    weighted = make_model(grounding_loss_weight=0.5)
    loss, info = weighted.loss(future, first, [INSTRUCTION] * 2, [COMPONENTS] * 2, generator=g(), chosen=chosen)
    assert loss.item() == pytest.approx(info["diffusion_loss"] + 0.5 * info["grounding_loss"], rel=1e-5)
    loss.backward()
    assert weighted.denoiser.grounding.film.weight.grad.abs().sum() > 0
    unweighted = make_model(grounding_loss_weight=0.0)
    loss0, info0 = unweighted.loss(future, first, [INSTRUCTION] * 2, [COMPONENTS] * 2, generator=g(), chosen=chosen)
    assert loss0.item() == pytest.approx(info0["diffusion_loss"])
    assert info0["grounding_loss"] == pytest.approx(info["grounding_loss"])
    # the null condition alone has no map and so no grounding target
    _, info_null = weighted.loss(future, first, [INSTRUCTION] * 2, [COMPONENTS] * 2, generator=g(), chosen=[[None], [None]])
    assert "grounding_loss" not in info_null


def scenes(n: int, generator: torch.Generator) -> tuple[torch.Tensor, list]:
    """n 8 x 8 frames on a grey table with a red and a green 2 x 2 block at random, distinct places."""
    first = torch.full((n, 3, 8, 8), -0.5)
    places = []
    for k in range(n):
        while True:
            (r1, c1), (r2, c2) = torch.randint(0, 7, (2, 2), generator=generator).tolist()
            if abs(r1 - r2) > 2 or abs(c1 - c2) > 2:
                break
        first[k, :, r1:r1 + 2, c1:c1 + 2] = torch.tensor([1.0, -1.0, -1.0])[:, None, None]
        first[k, :, r2:r2 + 2, c2:c2 + 2] = torch.tensor([-1.0, 1.0, -1.0])[:, None, None]
        places.append(((r1, c1), (r2, c2)))
    return first, places


def test_the_auxiliary_target_ties_each_colour_word_to_its_block():
    """Trained on where the plan changes (the named block leaves), the map follows the word to its block."""
    model = make_model(grounding_loss_weight=1.0, condition_dropout_prob=0.0)
    opt = torch.optim.Adam([*model.denoiser.grounding.parameters(), *model.denoiser.text_encoder.parameters()], lr=1e-2)
    words = ["move red block", "move green block"]
    for step in range(200):
        g = torch.Generator().manual_seed(step)
        first, places = scenes(8, g)
        future = first[:, :, None].repeat(1, 1, 2, 1, 1)
        chosen = [[words[k % 2]] for k in range(8)]
        for k, ((r1, c1), (r2, c2)) in enumerate(places):
            r, c = (r1, c1) if k % 2 == 0 else (r2, c2)
            future[k, :, :, r:r + 2, c:c + 2] = -0.5  # the named block is gone from the plan
        opt.zero_grad()
        model.loss(future, first, ["x"] * 8, [words] * 8, generator=g, chosen=chosen)[0].backward()
        opt.step()
    first, places = scenes(16, torch.Generator().manual_seed(10_000))
    rows = [words] * 16
    with torch.no_grad():
        tokens, mask = model.encode_conditions(rows)
        maps = model.grounding_maps(rows, tokens, mask, first)[:, :, 0]  # (16, 2, 8, 8)
    peaks = maps.flatten(2).argmax(2)  # (16, 2)
    hits = 0
    for k, ((r1, c1), (r2, c2)) in enumerate(places):
        for word, (r, c) in enumerate([(r1, c1), (r2, c2)]):
            pr, pc = divmod(int(peaks[k, word]), 8)
            hits += r <= pr <= r + 1 and c <= pc <= c + 1
    assert hits >= 28  # of 32: each word's map peaks on its own block, not the other one


def test_sampling_composes_with_grounding_maps_and_the_ema_weights():
    model = make_model()
    with torch.no_grad():  # an untrained U-Net outputs zeros (its last convs start at zero): give it weights that read
        for name, param in model.denoiser.named_parameters():
            if name.startswith("unet.") and not param.any():
                param.normal_(0, 0.1)
            model.ema.shadow(name).copy_(param)
    first = torch.rand(1, 3, 8, 8) * 2 - 1
    noise = torch.randn(1, 3, 2, 8, 8)
    args = (first, [INSTRUCTION], [COMPONENTS], 2, 2, 2.0)
    plan = model.sample(*args, noise=noise)
    assert plan.shape == (1, 3, 2, 8, 8)
    torch.testing.assert_close(plan, model.sample(*args, noise=noise, batched=False))
    with torch.no_grad():  # the EMA copy of the grounding network is what sampling reads
        model.ema.shadow("grounding.embed.weight").mul_(0.0)
        model.ema.shadow("grounding.embed.bias").add_(5.0)
    assert not torch.allclose(plan, model.sample(*args, noise=noise))


def test_policy_config_rejects_bad_grounding_values():
    from lerobot_policy_robodreamer import RoboDreamerConfig

    with pytest.raises(ValueError, match="grounding_channels"):
        RoboDreamerConfig(grounding_channels=-1)
    with pytest.raises(ValueError, match="grounding_loss_weight"):
        RoboDreamerConfig(grounding_loss_weight=-0.1)
    with pytest.raises(ValueError, match="grounding_target"):
        RoboDreamerConfig(grounding_target="destination")
    with pytest.raises(ValueError, match="needs grounding_channels >= 2"):
        RoboDreamerConfig(grounding_channels=1, grounding_target="roles")


def test_a_latent_world_model_grounds_its_conditions_in_pixels_also_for_the_guidance_null_pass():
    from lerobot_robodreamer.frame_autoencoder import FrameAutoencoder

    torch.manual_seed(0)
    autoencoder = FrameAutoencoder((8, 8), 4, 16)
    autoencoder.is_trained.fill_(True)  # random weights suffice: only the shapes the grounding network reads matter
    unet = VideoUNetConfig(in_channels=4, channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4,
                           grounding_channels=2)
    model = VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8), autoencoder=autoencoder,
                            grounding=GroundingMap(16, 2, width=8, downsampling=autoencoder.downsampling))
    first = torch.rand(2, 3, 16, 16) * 2 - 1
    future = torch.rand(2, 3, 2, 16, 16) * 2 - 1
    noise = torch.randn(2, 4, 2, 16 // autoencoder.downsampling, 16 // autoencoder.downsampling)
    conditions = [COMPONENTS, COMPONENTS[:1]]
    # guidance != 1 adds a pass with the null condition: its maps are zeros, read from the pixel frame like the others
    error = model.denoising_error(future, first, conditions, noise, torch.tensor([1, 50]), guidance_scale=3.0)
    assert error.shape == (2,) and torch.isfinite(error).all()


def moved_block_clip() -> tuple[torch.Tensor, torch.Tensor]:
    """A 16 x 16 grey table: a red 4 x 4 block goes from the top-left to the bottom-right cell of a 4 x 4 grid,
    and a grey gripper (unsaturated) goes from the top-right to the bottom-left one."""
    first = torch.full((1, 3, 16, 16), -0.2)
    first[0, :, 0:4, 0:4] = torch.tensor([1.0, -1.0, -1.0])[:, None, None]
    first[0, :, 0:4, 12:16] = 0.6
    future = torch.full((1, 3, 2, 16, 16), -0.2)
    future[0, :, :, 12:16, 12:16] = torch.tensor([1.0, -1.0, -1.0])[:, None, None, None]
    future[0, :, :, 12:16, 0:4] = 0.6
    return future, first


def test_departure_and_arrival_maps_mark_where_the_object_leaves_and_where_it_arrives():
    future, first = moved_block_clip()
    departure, arrival = departure_and_arrival_maps(future, first, 4)
    assert divmod(int(departure.flatten().argmax()), 4) == (0, 0)
    assert divmod(int(arrival.flatten().argmax()), 4) == (3, 3)
    assert departure[0, 0, 3, 3] == 0 and arrival[0, 0, 0, 0] == 0
    assert departure[0, 0, 0, 3] == 0 and arrival[0, 0, 3, 0] == 0  # the grey gripper is not an object
    changed = change_map(future, first, 4)
    assert (changed[0, 0] > 0.5).sum() == 4  # the change map holds both places and both gripper places
    # nothing saturated moves: both fall back to the change map
    still = first[:, :, None].repeat(1, 1, 2, 1, 1)
    still[0, :, :, 12:16, 0:4] = 0.6
    d, a = departure_and_arrival_maps(still, first, 4)
    assert torch.equal(d, change_map(still, first, 4)) and torch.equal(a, d)


def test_each_component_gets_the_grounding_role_it_names():
    assert condition_role("move red block", INSTRUCTION, COMPONENTS) == "departure"
    assert condition_role("near blue block", INSTRUCTION, COMPONENTS) == "arrival"
    assert condition_role(INSTRUCTION, INSTRUCTION, COMPONENTS) == "whole"
    assert condition_role("pick red block", "pick red block", ["pick red block"]) == "whole"
    future, first = moved_block_clip()
    departure, arrival = departure_and_arrival_maps(future, first, 4)
    target = role_target(future.repeat(3, 1, 1, 1, 1), first.repeat(3, 1, 1, 1), 4, ["whole", "departure", "arrival"])
    assert target.shape == (3, 2, 4, 4)
    assert torch.equal(target[0], torch.cat([departure, arrival], 1)[0])  # the sentence names both
    assert torch.equal(target[1, 0], departure[0, 0]) and not target[1, 1].any()  # the verb phrase: where it leaves
    assert torch.equal(target[2, 1], arrival[0, 0]) and not target[2, 0].any()  # the relation: where it arrives
    with pytest.raises(ValueError, match="Unknown grounding roles"):
        role_target(future, first, 4, ["destination"])


@pytest.mark.parametrize("target, condition", [("change", "move red block"), ("roles", "move red block"),
                                               ("roles", "near blue block"), ("roles", INSTRUCTION)])
def test_the_loss_trains_each_condition_on_its_roles_target(target, condition):
    future, first = moved_block_clip()
    model = make_model(grounding_loss_weight=1.0, grounding_target=target)
    chosen = [[condition]]
    _, info = model.loss(future, first, [INSTRUCTION], [COMPONENTS], generator=torch.Generator().manual_seed(0),
                         chosen=chosen)
    with torch.no_grad():
        tokens, mask = model.encode_conditions(chosen)
        logits = model.grounding_maps(chosen, tokens, mask, first)[:, 0]
    if target == "change":
        logits, expected = logits[:, :1], change_map(future, first, logits.shape[-1])
        other = role_target(future, first, logits.shape[-1], ["departure"])[:, :1]
    else:
        role = condition_role(condition, INSTRUCTION, COMPONENTS)
        expected = role_target(future, first, logits.shape[-1], [role])
        other = role_target(future, first, logits.shape[-1], ["arrival" if role != "arrival" else "departure"])
    bce = torch.nn.functional.binary_cross_entropy_with_logits
    assert info["grounding_loss"] == pytest.approx(bce(logits, expected).item(), rel=1e-5)
    assert info["grounding_loss"] != pytest.approx(bce(logits, other).item(), rel=1e-5)  # not the other role's


def test_an_unknown_grounding_target_is_refused():
    with pytest.raises(ValueError, match="grounding_target must be one of"):
        make_model(grounding_target="destination")
    with pytest.raises(ValueError, match="needs 2 grounding channels"):
        make_model(channels=1, grounding_target="roles")


def test_teacher_forcing_gives_the_unet_the_true_target_instead_of_the_map():
    """With probability 1 every language pass reads its target: the denoising loss no longer depends on the map."""
    future, first = moved_block_clip()
    chosen = [["move red block", "near blue block"]]

    def diffusion_loss(model):
        return model.loss(future, first, [INSTRUCTION], [COMPONENTS], generator=torch.Generator().manual_seed(0),
                          chosen=chosen)[1]["diffusion_loss"]

    for forcing, depends in ((1.0, False), (0.0, True)):
        model = make_model(channels=2, grounding_target="roles", grounding_teacher_forcing=forcing)
        with torch.no_grad():  # no zero-initialised layer may hide what the stem reads
            for parameter in model.denoiser.unet.parameters():
                parameter.normal_(0.0, 0.3)
        before = diffusion_loss(model)
        with torch.no_grad():
            model.denoiser.grounding.head[-1].bias.add_(3.0)  # another map
        assert (diffusion_loss(model) != pytest.approx(before, rel=1e-6)) == depends


def test_with_teacher_forcing_the_unet_reads_probabilities_and_zeros_for_the_null_slot():
    model = make_model(channels=2, grounding_teacher_forcing=0.5)
    rows = [[None, "move red block"]]
    first = torch.rand(1, 3, 8, 8) * 2 - 1
    with torch.no_grad():
        tokens, mask = model.encode_conditions(rows)
        maps = model.grounding_maps(rows, tokens, mask, first)
        inputs = model.grounding_inputs(maps, rows)
    assert not inputs[0, 0].any()  # the null condition has no map
    assert torch.allclose(inputs[0, 1, 0], maps[0, 1, 0].sigmoid()) and torch.equal(inputs[0, 1, 1], maps[0, 1, 1])
    plain = make_model(channels=2)
    assert plain.grounding_inputs(maps, rows) is maps
    with pytest.raises(ValueError, match="grounding_teacher_forcing"):
        make_model(grounding_teacher_forcing=1.5)


def test_a_shared_canvas_gives_every_language_pass_the_maps_of_all_components():
    maps = torch.randn(1, 3, 2, 4, 4)
    rows = [[None, "move red block", "near blue block"]]
    canvas = VideoWorldModel.shared_canvas(maps, rows)
    assert not canvas[0, 0].any()  # the null slot
    assert torch.equal(canvas[0, 1], torch.maximum(maps[0, 1], maps[0, 2])) and torch.equal(canvas[0, 1], canvas[0, 2])


def test_with_a_shared_canvas_the_loss_trains_the_components_maps_and_a_verb_pass_reads_the_relations_map():
    future, first = moved_block_clip()

    def losses(chosen, **kw):
        model = make_model(channels=2, grounding_target="roles", grounding_shared=True, **kw)
        with torch.no_grad():
            for parameter in model.denoiser.unet.parameters():
                parameter.normal_(0.0, 0.3)
        g = torch.Generator().manual_seed(0)
        return model, model.loss(future, first, [INSTRUCTION], [COMPONENTS], generator=g, chosen=chosen)

    model, (loss, info) = losses([["move red block"]], grounding_loss_weight=1.0)
    loss.backward()
    assert info["grounding_loss"] > 0 and model.denoiser.grounding.film.weight.grad.abs().sum() > 0
    # the verb pass reads the relation's map too: perturbing the relation's tokens changes its denoising loss
    before = info["diffusion_loss"]
    with torch.no_grad():
        model.denoiser.grounding.head[-1].bias.add_(2.0)
    after = model.loss(future, first, [INSTRUCTION], [COMPONENTS], generator=torch.Generator().manual_seed(0),
                       chosen=[["move red block"]])[1]["diffusion_loss"]
    assert after != pytest.approx(before, rel=1e-6)


def test_map_agreement_prefers_the_plan_that_moves_the_named_block_to_the_named_place():
    future, first = moved_block_clip()  # red: top-left cell -> bottom-right cell
    canvas = torch.zeros(1, 2, 4, 4)
    canvas[0, 0, 0, 0] = 1.0  # the verb phrase's map: the red block is here
    canvas[0, 1, 3, 3] = 1.0  # the relation's map: it goes there
    wrong_place = torch.full_like(future, -0.2)
    wrong_place[0, :, :, 0:4, 12:16] = torch.tensor([1.0, -1.0, -1.0])[:, None, None, None]  # to the top-right cell
    still = first[:, :, None].repeat(1, 1, 2, 1, 1)  # nothing moves (a hover draws this)
    other_block = first[:, :, None].repeat(1, 1, 2, 1, 1)
    other_block[0, :, :, 8:12, 4:8] = torch.tensor([-1.0, -1.0, 1.0])[:, None, None, None]  # a blue block appears
    videos = torch.stack([wrong_place, still, future, other_block])  # (N=4, B=1, C, T, H, W)
    scores = map_agreement(videos, first, canvas)
    assert scores.shape == (4, 1)
    assert int(scores[:, 0].argmax()) == 2 and scores[2, 0] == pytest.approx(1.0)
    assert scores[0, 0] < 1.0 and scores[3, 0] < 1.0
    # per row: a second row whose canvas points at the top-right cell instead picks the wrong_place plan
    canvas2 = torch.cat([canvas, canvas.clone()])
    canvas2[1, 1] = 0.0
    canvas2[1, 1, 0, 3] = 1.0
    two_rows = torch.cat([videos, videos], dim=1)
    assert map_agreement(two_rows, first.repeat(2, 1, 1, 1), canvas2).argmax(0).tolist() == [2, 0]


def test_the_grounding_canvas_is_the_maximum_of_the_language_slots_probabilities():
    model = make_model(channels=2, grounding_target="roles")
    _, first = moved_block_clip()
    canvas = model.grounding_canvas(first, [INSTRUCTION], [COMPONENTS], use_ema=False)
    rows = model.sampling_conditions([INSTRUCTION], [COMPONENTS])
    tokens, mask = model.encode_conditions(rows)
    maps = model.grounding_maps(rows, tokens, mask, first)[:, :, :2].sigmoid()  # (1, 3 slots, 2, 16, 16)
    assert canvas.shape == (1, 2, 16, 16)  # a pixel world model: the U-Net grid is the frame
    assert torch.allclose(canvas[0], torch.maximum(maps[0, 1], maps[0, 2]))  # the null slot plays no part
    with pytest.raises(ValueError, match="grounding_target='roles'"):
        make_model(channels=2).grounding_canvas(first, [INSTRUCTION], [COMPONENTS])
