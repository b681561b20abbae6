import pytest
import torch

from lerobot_robodreamer.inverse_dynamics import InverseDynamicsModel
from lerobot_robodreamer.planner import prepare_frames


@pytest.mark.parametrize("backbone", ["resnet18", "small_cnn"])
def test_shapes(backbone):
    idm = InverseDynamicsModel(state_dim=4, action_dim=3, actions_per_pair=5, backbone=backbone)
    out = idm(torch.randn(2, 3, 32, 32), torch.randn(2, 3, 32, 32), torch.randn(2, 4))
    assert out.shape == (2, 5, 3)


def test_small_cnn_is_small():
    """The point of small_cnn: a checkpoint that fits in a git repository."""
    params = lambda m: sum(p.numel() for p in m.parameters())
    small = InverseDynamicsModel(state_dim=4, action_dim=4, actions_per_pair=4, backbone="small_cnn")
    large = InverseDynamicsModel(state_dim=4, action_dim=4, actions_per_pair=4)
    assert params(small) < 0.1 * params(large)


def test_unknown_backbone_is_named_in_the_error():
    with pytest.raises(ValueError, match="'vit'.*resnet18"):
        InverseDynamicsModel(state_dim=4, action_dim=4, actions_per_pair=4, backbone="vit")


@pytest.mark.parametrize("backbone", ["resnet18", "small_cnn"])
def test_learns_the_displacement_between_two_frames(backbone):
    """Frames show a bright dot that moves by the action; the model must read the motion off the pixels."""
    torch.manual_seed(0)
    idm = InverseDynamicsModel(state_dim=2, action_dim=2, actions_per_pair=1, hidden_dim=64, backbone=backbone)
    opt = torch.optim.Adam(idm.parameters(), lr=1e-3)

    def batch(n, seed):
        g = torch.Generator().manual_seed(seed)
        start = torch.randint(6, 10, (n, 2), generator=g)
        move = torch.randint(-3, 4, (n, 2), generator=g)
        a, b = -torch.ones(n, 3, 16, 16), -torch.ones(n, 3, 16, 16)
        for i in range(n):
            (y, x), (dy, dx) = start[i].tolist(), move[i].tolist()
            a[i, :, y - 1 : y + 2, x - 1 : x + 2] = 1
            b[i, :, y + dy - 1 : y + dy + 2, x + dx - 1 : x + dx + 2] = 1
        return a, b, torch.zeros(n, 2), move.float()[:, None] / 3

    test = batch(64, 999)
    idm.eval()
    with torch.no_grad():
        before = (idm(*test[:3]) - test[3]).pow(2).mean().item()
    idm.train()
    for step in range(80):
        a, b, s, y = batch(16, step)
        opt.zero_grad()
        (idm(a, b, s) - y).pow(2).mean().backward()
        opt.step()
    idm.eval()
    with torch.no_grad():
        after = (idm(*test[:3]) - test[3]).pow(2).mean().item()
    assert after < 0.5 * before


def test_prepare_frames_resizes_and_maps_to_minus_one_one():
    images = torch.rand(2, 5, 3, 64, 48)
    out = prepare_frames(images, 32)
    assert out.shape == (2, 5, 3, 32, 32)
    assert out.min() >= -1 and out.max() <= 1
    flat = torch.full((1, 3, 64, 64), 0.5)
    torch.testing.assert_close(prepare_frames(flat, 32), torch.zeros(1, 3, 32, 32))


def test_plan_noise_reaches_only_the_imagined_frames():
    """`plan_noise` perturbs frames 1..K (what a world model imagines), never frame 0 (the real observation)."""
    from lerobot_robodreamer.planner import RoboDreamerPlanner

    seen = []

    class Recorder(InverseDynamicsModel):
        def forward(self, frame_a, frame_b, state, gap=None, instructions=None):
            seen.append((frame_a.clone(), frame_b.clone()))
            return super().forward(frame_a, frame_b, state, gap)

    planner = RoboDreamerPlanner(None, Recorder(state_dim=4, action_dim=4, actions_per_pair=2, backbone="small_cnn"), 2)
    frames = torch.zeros(3, 3, 3, 16, 16)  # (B, K+1, C, H, W): K = 2 pairs
    args = (torch.zeros(3, 3, 4), torch.zeros(3, 4, 4), None)
    clean = planner.inverse_dynamics_loss(frames, *args)
    noisy = planner.inverse_dynamics_loss(frames, *args, plan_noise=0.3)
    (_, b0), (a1, b1) = seen
    first_frames = a1.view(3, 2, 3, 16, 16)[:, 0]
    assert torch.equal(first_frames, frames[:, 0])  # frame 0 untouched
    assert 0.2 < b1.std().item() < 0.4 and torch.equal(b0, torch.zeros_like(b0))
    assert not torch.isclose(clean, noisy)


def test_gap_input_tells_apart_pairs_that_look_alike():
    """Two identical frames, a target that depends only on the gap: learnable only by reading the gap."""
    torch.manual_seed(0)
    frames = torch.zeros(32, 3, 16, 16)
    gap = torch.arange(32) % 4 + 1
    target = (gap.float() / 4 - 0.5)[:, None, None].expand(32, 1, 2)

    def fit(idm):
        opt = torch.optim.Adam(idm.parameters(), lr=3e-3)
        for _ in range(60):
            opt.zero_grad()
            loss = (idm(frames, frames, torch.zeros(32, 2), gap) - target).pow(2).mean()
            loss.backward()
            opt.step()
        return loss.item()

    blind = fit(InverseDynamicsModel(state_dim=2, action_dim=2, actions_per_pair=1, hidden_dim=32, backbone="small_cnn"))
    reading = fit(InverseDynamicsModel(state_dim=2, action_dim=2, actions_per_pair=1, hidden_dim=32, backbone="small_cnn",
                                       max_gap=4))
    assert blind > 0.05 and reading < 0.2 * blind  # the blind model can only predict the mean (variance 0.078)
    with pytest.raises(ValueError, match="max_gap"):
        InverseDynamicsModel(state_dim=2, action_dim=2, actions_per_pair=1, max_gap=0)


def test_keypoints_tell_where_a_block_is_which_the_average_pool_blurs():
    """Frame b holds one 2x2 block; the target is its position. With the CNN's features frozen (its random init), the
    head reads held-out positions better from their keypoints than from their average pool. (Trained end to end, the
    small CNN learns positions through its zero padding in either case: with torch 2.11 both reach ~0.07.)"""

    def blocks(n: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        xy = torch.randint(0, 15, (n, 2), generator=generator)
        frames = -torch.ones(n, 3, 16, 16)
        for i, (x, y) in enumerate(xy.tolist()):
            frames[i, :, y : y + 2, x : x + 2] = 1
        return frames, (xy.float() / 14 * 2 - 1)[:, None, :]  # (n, 1, 2) in [-1, 1]

    generator = torch.Generator().manual_seed(0)
    (train, train_xy), (held_out, held_out_xy) = blocks(64, generator), blocks(64, generator)
    empty, state = -torch.ones(64, 3, 16, 16), torch.zeros(64, 2)

    def held_out_error(keypoints: int, seed: int) -> float:
        torch.manual_seed(seed)
        idm = InverseDynamicsModel(state_dim=2, action_dim=2, actions_per_pair=1, hidden_dim=32, backbone="small_cnn",
                                   keypoints=keypoints, image_size=16)
        opt = torch.optim.Adam([p for n, p in idm.named_parameters() if not n.startswith("backbone.")], lr=3e-3)
        for _ in range(60):
            opt.zero_grad()
            (idm(empty, train, state) - train_xy).pow(2).mean().backward()
            opt.step()
        with torch.no_grad():
            return (idm(empty, held_out, state) - held_out_xy).pow(2).mean().item()

    for seed in range(3):
        pooled, located = held_out_error(0, seed), held_out_error(8, seed)
        assert pooled > 0.15 and located < 0.8 * pooled  # positions have variance ~0.36


def test_keypoints_start_at_zero_so_a_model_without_them_continues_unchanged():
    torch.manual_seed(0)
    plain = InverseDynamicsModel(state_dim=3, action_dim=2, actions_per_pair=2, hidden_dim=32, backbone="small_cnn")
    with_keypoints = InverseDynamicsModel(state_dim=3, action_dim=2, actions_per_pair=2, hidden_dim=32,
                                          backbone="small_cnn", keypoints=4, image_size=16)
    missing = with_keypoints.load_state_dict(plain.state_dict(), strict=False).missing_keys
    assert missing and all(k.startswith("keypoint") for k in missing)
    frame_a, frame_b, state = torch.randn(5, 3, 16, 16), torch.randn(5, 3, 16, 16), torch.randn(5, 3)
    torch.testing.assert_close(with_keypoints(frame_a, frame_b, state), plain(frame_a, frame_b, state))
    for bad in ({"backbone": "resnet18", "image_size": 16}, {"backbone": "small_cnn", "image_size": None},
                {"backbone": "small_cnn", "image_size": 18}):
        with pytest.raises(ValueError, match="keypoints"):
            InverseDynamicsModel(state_dim=3, action_dim=2, actions_per_pair=2, keypoints=4, **bad)


def test_instruction_vectors_start_at_zero_and_then_tell_a_push_from_a_carry():
    torch.manual_seed(0)
    plain = InverseDynamicsModel(state_dim=3, action_dim=2, actions_per_pair=2, hidden_dim=32, backbone="small_cnn")
    reading = InverseDynamicsModel(state_dim=3, action_dim=2, actions_per_pair=2, hidden_dim=32, backbone="small_cnn",
                                   instruction_buckets=64)
    assert reading.load_state_dict(plain.state_dict(), strict=False).missing_keys == ["instruction_embedding.weight"]
    frames, state = torch.randn(1, 3, 16, 16).expand(2, -1, -1, -1), torch.randn(1, 3).expand(2, -1)
    texts = ["push red block near blue block", "move red block near blue block"]
    torch.testing.assert_close(reading(frames, frames, state, instructions=texts), plain(frames, frames, state))
    with torch.no_grad():
        reading.instruction_embedding.weight.normal_()  # as training moves them
    push, carry = reading(frames, frames, state, instructions=texts)  # the same frames, one word apart
    assert not torch.allclose(push, carry)
    with pytest.raises(ValueError, match="instruction"):
        reading(frames, frames, state, instructions=texts[:1])


def test_plan_target_loss_is_the_real_pair_loss_when_the_targets_are_the_next_frames():
    """`plan_target_inverse_dynamics_loss` pairs frame k with a recorded plan frame and the actions after frame k:
    given the window's own next frames as targets (gap 1) it is `inverse_dynamics_loss` exactly; another target or
    other labels change it, and mismatched shapes are refused by name."""
    from lerobot_robodreamer.planner import RoboDreamerPlanner

    torch.manual_seed(0)
    planner = RoboDreamerPlanner(None, InverseDynamicsModel(state_dim=4, action_dim=4, actions_per_pair=2,
                                                            backbone="small_cnn"), 2)
    frames, states, actions = torch.rand(3, 4, 3, 16, 16) * 2 - 1, torch.randn(3, 4, 4), torch.randn(3, 6, 4)
    is_pad = torch.zeros(3, 6, dtype=torch.bool)
    is_pad[0, 4:] = True
    real = planner.inverse_dynamics_loss(frames, states, actions, is_pad)
    gaps = torch.ones(3, 3, dtype=torch.long)
    recorded = planner.plan_target_inverse_dynamics_loss(frames[:, :3], frames[:, 1:], gaps, states, actions, is_pad)
    torch.testing.assert_close(recorded, real)
    other = planner.plan_target_inverse_dynamics_loss(frames[:, :3], frames[:, 1:].flip(0), gaps, states, actions, is_pad)
    assert not torch.isclose(other, real)
    with pytest.raises(ValueError, match=r"plan targets \(B, K, C, H, W\)"):
        planner.plan_target_inverse_dynamics_loss(frames[:, :3], frames[:, 2:], gaps, states, actions, is_pad)
    # a pair of weight 0 (its plan was not aligned) counts as padding; the weights are one per pair
    weights = torch.ones(3, 3)
    weights[1, 0] = 0
    padded = is_pad.clone()
    padded[1, :2] = True
    torch.testing.assert_close(
        planner.plan_target_inverse_dynamics_loss(frames[:, :3], frames[:, 1:], gaps, states, actions, is_pad, weights=weights),
        planner.plan_target_inverse_dynamics_loss(frames[:, :3], frames[:, 1:], gaps, states, actions, padded))
    with pytest.raises(ValueError, match="weights must be"):
        planner.plan_target_inverse_dynamics_loss(frames[:, :3], frames[:, 1:], gaps, states, actions, is_pad,
                                                  weights=torch.ones(3, 2))
