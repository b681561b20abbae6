"""The policy's own behaviour: action queue and re-planning, imagined videos, input errors."""

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_policy_robodreamer import RoboDreamerConfig, RoboDreamerPolicy, make_robodreamer_pre_post_processors
from lerobot_robodreamer.planner import prepare_frames

CAMERA = "observation.image"
TASKS = ["move red block near blue block", "pick red block"]


def make_policy(**overrides) -> RoboDreamerPolicy:
    torch.manual_seed(0)
    kwargs = dict(
        device="cpu",
        input_features={CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 48, 48)), OBS_STATE: PolicyFeature(FeatureType.STATE, (4,))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))},
        image_size=16, unet_channels=(8, 16), attention_levels=(False, True), norm_groups=4, cond_dim=16,
        plan_frames=2, frame_stride=3, replan_every=5, num_inference_steps=2,
    )
    kwargs.update(overrides)
    return RoboDreamerPolicy(RoboDreamerConfig(**kwargs))


def observation(batch=2):
    return {CAMERA: torch.rand(batch, 3, 48, 48), OBS_STATE: torch.rand(batch, 4), "task": TASKS[:batch]}


def training_batch(policy, batch=2):
    k, s = policy.config.plan_frames, policy.config.frame_stride
    return {CAMERA: torch.rand(batch, k + 1, 3, 48, 48), OBS_STATE: torch.rand(batch, k + 1, 4),
            ACTION: torch.rand(batch, k * s, 4), f"{ACTION}_is_pad": torch.zeros(batch, k * s, dtype=torch.bool),
            "task": TASKS[:batch]}


def test_delta_indices_ask_for_the_plan_window():
    cfg = make_policy().config
    assert cfg.observation_delta_indices == [0, 3, 6]
    assert cfg.action_delta_indices == [0, 1, 2, 3, 4, 5]
    # a world-model-only stage reads no action: one index, not the plan window's rows (each decoded in full)
    cfg.train_parts = ("world_model",)
    assert cfg.action_delta_indices == [0] and cfg.observation_delta_indices == [0, 3, 6]
    policy = make_policy(train_parts=("world_model",))
    batch = training_batch(policy)
    batch[ACTION], batch[f"{ACTION}_is_pad"] = batch[ACTION][:, :1], batch[f"{ACTION}_is_pad"][:, :1]
    loss, info = policy(batch)
    assert torch.isfinite(loss) and "idm_loss" not in info


def test_forward_reports_both_losses_and_backpropagates():
    policy = make_policy()
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    loss, info = policy(pre(training_batch(policy)))
    loss.backward()
    assert {"diffusion_loss", "idm_loss"} <= set(info)
    assert torch.isfinite(loss)


def test_train_parts_inverse_dynamics_only_never_runs_the_world_model(monkeypatch):
    policy = make_policy(train_parts=("inverse_dynamics",))
    wm = policy.planner.world_model
    monkeypatch.setattr(wm, "loss", lambda *a, **k: pytest.fail("the world model ran"))
    monkeypatch.setattr(wm, "update_ema", lambda: pytest.fail("EMA updated for an untrained world model"))
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    loss, info = policy(pre(training_batch(policy)))
    loss.backward()
    policy.update()
    assert set(info) == {"idm_loss"} and loss.item() == pytest.approx(info["idm_loss"])
    optimised = {id(p) for p in policy.get_optim_params()}
    assert optimised == {id(p) for p in policy.planner.inverse_dynamics.parameters()}
    assert all(p.grad is None for p in wm.parameters())


def test_the_imagined_plan_loss_trains_the_idm_on_the_world_models_own_first_frame(monkeypatch):
    policy = make_policy(train_parts=("inverse_dynamics",), idm_imagined_plan_weight=0.5)
    wm, planner = policy.planner.world_model, policy.planner
    drawn = torch.rand(2, 3, policy.config.plan_frames, 16, 16) * 2 - 1  # what this "world model" imagines
    seen = {}

    def sample(frame, instructions, components, **kwargs):
        seen.update(training=wm.training, grad=torch.is_grad_enabled(), tasks=list(instructions), **kwargs)
        return drawn

    monkeypatch.setattr(wm, "sample", sample)
    monkeypatch.setattr(wm, "loss", lambda *a, **k: pytest.fail("the world model trained"))
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    batch = pre(training_batch(policy))
    policy.train()
    loss, info = policy(batch)
    loss.backward()
    # sampled as at inference (eval mode, no gradient, the inference sampler settings), training mode restored
    assert seen["training"] is False and seen["grad"] is False and wm.training
    assert seen["tasks"] == TASKS and seen["num_inference_steps"] == 2 and seen["num_frames"] == 2
    assert set(info) == {"idm_loss", "idm_imagined_loss"}
    assert loss.item() == pytest.approx(info["idm_loss"] + 0.5 * info["idm_imagined_loss"])
    assert all(p.grad is None for p in wm.parameters())
    # the imagined loss reads (current frame, the plan's FIRST frame) against the first `frame_stride` actions
    frames = prepare_frames(batch[CAMERA][:, 0], 16)
    stride = policy.config.frame_stride
    with torch.no_grad():
        pred = planner.inverse_dynamics(frames, drawn[:, :, 0], batch[OBS_STATE][:, 0])
    expected = (pred - batch[ACTION][:, :stride]).pow(2).mean()
    assert info["idm_imagined_loss"] == pytest.approx(expected.item(), rel=1e-5)
    drawn[:, :, 1:] = 5.0  # later plan frames do not enter it
    with torch.no_grad():
        assert policy(batch)[1]["idm_imagined_loss"] == pytest.approx(expected.item(), rel=1e-5)
    # padded steps do not count
    batch[f"{ACTION}_is_pad"][:, 1:stride] = True
    with torch.no_grad():
        padded = policy(batch)[1]["idm_imagined_loss"]
    assert padded == pytest.approx((pred - batch[ACTION][:, :stride]).pow(2).mean(-1)[:, :1].mean().item(), rel=1e-5)
    with pytest.raises(ValueError, match="idm_imagined_plan_weight"):
        make_policy(idm_imagined_plan_weight=-1.0)
    # idm_imagined_plan_frame: the plan's last frame instead, which track_plan reads at the largest lookahead
    policy.config.idm_imagined_plan_frame = policy.config.plan_frames - 1
    batch[f"{ACTION}_is_pad"][:] = False
    drawn[:, :, -1] = torch.rand_like(drawn[:, :, -1]) * 2 - 1
    with torch.no_grad():
        pred = planner.inverse_dynamics(frames, drawn[:, :, -1], batch[OBS_STATE][:, 0])
        assert policy(batch)[1]["idm_imagined_loss"] == pytest.approx(
            (pred - batch[ACTION][:, :stride]).pow(2).mean().item(), rel=1e-5)
    with pytest.raises(ValueError, match="idm_imagined_plan_frame"):
        make_policy(idm_imagined_plan_frame=2)  # plan_frames is 2


def test_max_training_components_reaches_the_world_models_objective_and_is_checked():
    policy = make_policy(max_training_components=1)
    assert policy.planner.world_model.sampling.max_components == 1
    with pytest.raises(ValueError, match="max_training_components"):
        make_policy(max_training_components=-1)


def test_train_parts_world_model_only_skips_the_idm_and_bad_parts_are_named():
    policy = make_policy(train_parts=("world_model",))
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    _, info = policy(pre(training_batch(policy)))
    assert "diffusion_loss" in info and "idm_loss" not in info
    assert not {id(p) for p in policy.get_optim_params()} & {id(p) for p in policy.planner.inverse_dynamics.parameters()}
    for bad in ((), ("idm",)):
        with pytest.raises(ValueError, match="train_parts"):
            make_policy(train_parts=bad)


def test_padded_actions_do_not_count_in_the_idm_loss():
    policy = make_policy()
    batch = training_batch(policy)
    batch[f"{ACTION}_is_pad"][:, 3:] = True
    frames = torch.rand(2, 3, 3, 16, 16) * 2 - 1
    a = policy.planner.inverse_dynamics_loss(frames, batch[OBS_STATE], batch[ACTION], batch[f"{ACTION}_is_pad"])
    batch[ACTION][:, 3:] = 1e6
    b = policy.planner.inverse_dynamics_loss(frames, batch[OBS_STATE], batch[ACTION], batch[f"{ACTION}_is_pad"])
    torch.testing.assert_close(a, b)


def test_episode_plan_noise_is_drawn_once_per_episode_and_fresh_noise_at_every_plan():
    obs = observation()
    episode = make_policy(plan_noise="episode")
    first, again = episode.predict_action_chunk(obs), episode.predict_action_chunk(obs)
    torch.testing.assert_close(first, again)  # same state, same noise: the same plan (DDIM, eta = 0)
    episode.reset()
    assert not torch.allclose(first, episode.predict_action_chunk(obs))  # a new episode draws new noise
    fresh = make_policy()
    assert not torch.allclose(fresh.predict_action_chunk(obs), fresh.predict_action_chunk(obs))
    with pytest.raises(ValueError, match="plan_noise"):
        make_policy(plan_noise="fixed")


def test_held_gripper_holds_the_gripper_of_the_listed_verbs_only_and_leaves_the_arm():
    obs = {**observation(), "task": ["push red block near blue block", "move red block near blue block"]}
    torch.manual_seed(1)
    free = make_policy().select_action(obs)
    torch.manual_seed(1)
    held = make_policy(held_gripper={"push": 0.7}).select_action(obs)
    assert held[0, -1].item() == pytest.approx(0.7)
    torch.testing.assert_close(held[0, :-1], free[0, :-1])  # the arm as learned
    torch.testing.assert_close(held[1], free[1])  # a move is not held
    torch.manual_seed(1)
    off = make_policy(held_gripper={"push": 0.7}, apply_held_gripper=False).select_action(obs)
    torch.testing.assert_close(off, free)


def test_stall_replan_plans_anew_when_the_closed_gripper_holds_still_and_not_while_it_moves(monkeypatch):
    def run(states, closed_above, **overrides):
        settings = dict(stall_replan_steps=4, stall_replan_distance=0.1, stall_gripper_closed_above=closed_above)
        policy = make_policy(plan_frames=4, frame_stride=3, replan_every=12, track_plan=True, **{**settings, **overrides})
        plans = []
        original = policy.predict_action_chunk
        monkeypatch.setattr(policy, "predict_action_chunk", lambda batch, **kw: plans.append(1) or original(batch, **kw))
        for state in states:
            policy.select_action({**observation(), OBS_STATE: state})
        return len(plans)

    still = [torch.zeros(2, 4)] * 12
    moving = [torch.full((2, 4), 0.2 * k) for k in range(12)]
    # every action counts as closed: a still state re-plans after 4 steps and again 4 steps later (steps 4 and 8)
    assert run(still, closed_above=-1e9) == 3
    assert run(moving, closed_above=-1e9) == 1  # it moves: only the first plan
    assert run(still, closed_above=1e9) == 1  # the gripper is open: no stall
    assert run(still, closed_above=-1e9, stall_replan_steps=0) == 1  # off: the scheduled plans only
    with pytest.raises(ValueError, match="stall_replan_distance > 0"):
        make_policy(stall_replan_steps=4)


def test_select_action_replans_every_replan_every_steps(monkeypatch):
    policy = make_policy()
    calls = []
    original = policy.predict_action_chunk

    def counting(batch, **kw):
        calls.append(1)
        return original(batch, **kw)

    monkeypatch.setattr(policy, "predict_action_chunk", counting)
    actions = [policy.select_action(observation()) for _ in range(11)]
    assert all(a.shape == (2, 4) and torch.isfinite(a).all() for a in actions)
    assert len(calls) == 3  # steps 0, 5, 10
    policy.reset()
    policy.select_action(observation())
    assert len(calls) == 4


def test_track_plan_follows_one_plan_with_the_real_current_frame(monkeypatch):
    policy = make_policy(plan_frames=4, frame_stride=3, replan_every=9, track_plan=True)
    plans, reads = [], []
    original_chunk, original_idm = policy.predict_action_chunk, policy.planner.inverse_dynamics.forward

    def counting(batch, **kw):
        plans.append(1)
        return original_chunk(batch, **kw)

    def recording(frame_a, frame_b, state, gap=None, instructions=None):
        reads.append((frame_a.clone(), frame_b.clone(), state.clone()))
        return original_idm(frame_a, frame_b, state, gap, instructions)

    monkeypatch.setattr(policy, "predict_action_chunk", counting)
    monkeypatch.setattr(policy.planner.inverse_dynamics, "forward", recording)
    observations = [observation() for _ in range(10)]
    actions = []
    for step, obs in enumerate(observations):
        assert policy.plans_next_step() == (step in (0, 9))
        actions.append(policy.select_action(obs))
    assert all(a.shape == (2, 4) and torch.isfinite(a).all() for a in actions)
    assert len(plans) == 2  # steps 0 and 9: one plan per replan_every steps
    assert len(reads) == 4  # one read per frame_stride steps: 0, 3, 6 on the first plan, 9 on the second
    for (frame_a, _, state), step in zip(reads, (0, 3, 6, 9)):
        # the real current frame and state, not the plan's previous frame and the state of the re-plan
        torch.testing.assert_close(frame_a, prepare_frames(observations[step][CAMERA], 16))
        torch.testing.assert_close(state, observations[step][OBS_STATE])
    plan = policy._tracked_plan  # the second plan, of which frame 0 was read at step 9
    torch.testing.assert_close(reads[3][1], plan[:, :, 0])
    assert policy._tracked_steps == 3 and plan.shape[2] == 4
    policy.reset()
    assert policy.plans_next_step() and policy._tracked_plan is None
    with pytest.raises(ValueError, match="multiple of frame_stride"):
        make_policy(frame_stride=3, replan_every=5, track_plan=True)


def test_plan_lookahead_reads_a_later_plan_frame_capped_at_the_last(monkeypatch):
    policy = make_policy(plan_frames=4, frame_stride=3, replan_every=12, track_plan=True, plan_lookahead=2)
    targets, gaps = [], []
    original = policy.planner.inverse_dynamics.forward
    monkeypatch.setattr(policy.planner.inverse_dynamics, "forward",
                        lambda a, b, s, g=None, i=None: targets.append(b.clone()) or gaps.append(g.tolist()) or original(a, b, s, g, i))
    for _ in range(12):
        policy.select_action(observation())
    plan = policy._tracked_plan
    for target, frame in zip(targets, (2, 3, 3, 3)):  # frames 0+2, 1+2, then the last one (3)
        torch.testing.assert_close(target, plan[:, :, frame])
    # plan frame j shows step (j + 1) * 3 and the robot is at step 3 * read, so the gaps are 3, 3, 2, 1 frames
    assert gaps == [[3, 3], [3, 3], [2, 2], [1, 1]]
    with pytest.raises(ValueError, match="plan_lookahead"):
        make_policy(plan_lookahead=1)  # without track_plan


def test_tracked_plan_target_is_what_the_tracked_loop_reads(monkeypatch):
    """The public read of the followed plan (what loop_dagger_demos.py records) agrees with `_follow_tracked_plan`."""
    policy = make_policy(plan_frames=4, frame_stride=3, replan_every=12, track_plan=True, plan_lookahead=2)
    reads = []
    original = policy.planner.inverse_dynamics.forward
    monkeypatch.setattr(policy.planner.inverse_dynamics, "forward",
                        lambda a, b, s, g=None, i=None: reads.append((b.clone(), g.tolist())) or original(a, b, s, g, i))
    with pytest.raises(RuntimeError, match="No plan is being followed"):
        policy.tracked_plan_target(0)
    for _ in range(12):
        policy.select_action(observation())
    for read, (target, gap) in enumerate(reads):
        mine, my_gap = policy.tracked_plan_target(3 * read)
        torch.testing.assert_close(mine, target)
        assert my_gap.tolist() == gap


def test_idm_plan_target_key_pairs_each_frame_with_its_recorded_plan_frame(monkeypatch):
    """With `idm_plan_target_key` the IDM stage reads (window frame k, the recorded plan frame at k, its gap) and the
    labels after frame k; the window's own future frames are never a target."""
    policy = make_policy(train_parts=("inverse_dynamics",), idm_plan_target_key="observation.plan_target",
                         idm_plan_target_aligned_only=False)
    k = policy.config.plan_frames
    batch = training_batch(policy)
    batch["observation.plan_target"] = torch.rand(2, k + 1, 3, 16, 16)
    batch["observation.plan_target_gap"] = torch.tensor([[2.0, 1.0, 2.0], [1.0, 1.0, 2.0]])
    seen = []
    original = policy.planner.inverse_dynamics.forward
    monkeypatch.setattr(policy.planner.inverse_dynamics, "forward",
                        lambda a, b, s, g=None, i=None: seen.append((b.clone(), g.tolist())) or original(a, b, s, g, i))
    loss, info = policy(batch)
    loss.backward()
    (targets, gaps), = seen
    expected = prepare_frames(batch["observation.plan_target"][:, :k], 16).reshape(2 * k, 3, 16, 16)
    torch.testing.assert_close(targets, expected)
    assert gaps == [2, 1, 1, 1] and info["idm_loss"] > 0
    # aligned only (the default): the plans' verdicts weigh the pairs; none aligned, nothing to learn from
    policy.config.idm_plan_target_aligned_only = True
    with pytest.raises(KeyError, match="observation.plan_target_aligned"):
        policy(batch)
    batch["observation.plan_target_aligned"] = torch.zeros(2, k + 1)
    assert policy(batch)[0].item() == 0
    del batch["observation.plan_target_gap"]
    with pytest.raises(KeyError, match="observation.plan_target_gap"):
        policy(batch)


def test_track_read_every_reads_the_real_frame_at_every_step_towards_the_same_plan_frame(monkeypatch):
    policy = make_policy(plan_frames=4, frame_stride=3, replan_every=6, track_plan=True, track_read_every=1)
    reads = []
    original = policy.planner.inverse_dynamics.forward
    monkeypatch.setattr(policy.planner.inverse_dynamics, "forward",
                        lambda a, b, s, g=None, i=None: reads.append((a.clone(), b.clone(), s.clone())) or original(a, b, s, g, i))
    observations = [observation() for _ in range(7)]
    planned = []
    for obs in observations:
        planned.append(policy.plans_next_step())
        action = policy.select_action(obs)
        assert action.shape == (2, 4)
        first_plan = first_plan if len(planned) > 1 else policy._tracked_plan
    assert planned == [True, False, False, False, False, False, True]  # still one plan per replan_every steps
    assert len(reads) == 7  # one read per step, each from that step's real frame and state
    plan = policy._tracked_plan
    for (frame_a, _, state), obs in zip(reads, observations):
        torch.testing.assert_close(frame_a, prepare_frames(obs[CAMERA], 16))
        torch.testing.assert_close(state, obs[OBS_STATE])
    for step, frame in zip(range(6), (0, 0, 0, 1, 1, 1)):  # frame j until the robot reaches it, 3 steps each
        torch.testing.assert_close(reads[step][1], first_plan[:, :, frame])
    torch.testing.assert_close(reads[6][1], plan[:, :, 0])  # the second plan's first frame, read at step 6
    for bad in ({"track_read_every": 2}, {"track_read_every": 0}, {"track_read_every": 1, "track_plan": False}):
        with pytest.raises(ValueError, match="track_read_every"):
            make_policy(**{"plan_frames": 4, "frame_stride": 3, "replan_every": 6, "track_plan": True, **bad})


def test_idm_goal_gap_pairs_each_frame_with_one_further_ahead_in_the_window():
    policy = make_policy(plan_frames=4, frame_stride=3, idm_goal_gap=3)
    k = 4
    frames = torch.arange(k + 1, dtype=torch.float32).view(1, k + 1, 1, 1, 1).expand(64, k + 1, 3, 16, 16).contiguous()
    seen = []
    original = policy.planner.inverse_dynamics.forward

    def recording(frame_a, frame_b, state, gap=None, instructions=None):
        seen.append((frame_a[:, 0, 0, 0], frame_b[:, 0, 0, 0], gap))
        return original(frame_a, frame_b, state, gap, instructions)

    policy.planner.inverse_dynamics.forward = recording
    loss = policy.planner.inverse_dynamics_loss(frames, torch.rand(64, k + 1, 4), torch.rand(64, k * 3, 4), None,
                                                max_goal_gap=3)
    assert torch.isfinite(loss)
    (start, end, passed_gap), = seen
    gap = end - start
    assert passed_gap.tolist() == gap.long().tolist()  # the IDM is told each pair's gap (read with idm_gap_input)
    assert start.tolist() == list(range(k)) * 64  # every frame of the window starts one pair, in order
    assert gap.min() >= 1 and bool(((start + gap) <= k).all())  # forwards, and inside the window
    assert gap.max() == 3 and set(gap[start == 3].tolist()) == {1.0}  # up to the cap; the last pair has one choice
    with pytest.raises(ValueError, match="idm_goal_gap"):
        make_policy(plan_frames=4, idm_goal_gap=5)


def test_idm_gap_input_continues_a_checkpoint_trained_without_it(tmp_path):
    """Gap vectors start at zero: the same weights give the same actions until training moves them."""
    plain = make_policy(plan_frames=4, frame_stride=3, replan_every=12, track_plan=True, plan_lookahead=3,
                        idm_goal_gap=4)
    plain.save_pretrained(tmp_path)
    config = RoboDreamerConfig.from_pretrained(tmp_path)
    config.idm_gap_input = True  # what `lerobot-train --policy.path=... --policy.idm_gap_input=true` passes
    with_gap = RoboDreamerPolicy.from_pretrained(tmp_path, config=config)
    plain.eval()  # from_pretrained returns an eval-mode policy (batch norm on running statistics)
    assert with_gap.planner.inverse_dynamics.gap_embedding.weight.shape == (5, plain.config.idm_hidden_dim)
    frame_a, frame_b, state = torch.rand(3, 3, 16, 16) * 2 - 1, torch.rand(3, 3, 16, 16) * 2 - 1, torch.rand(3, 4)
    gap = torch.tensor([1, 2, 4])
    torch.testing.assert_close(with_gap.planner.inverse_dynamics(frame_a, frame_b, state, gap),
                               plain.planner.inverse_dynamics(frame_a, frame_b, state, gap))
    with torch.no_grad():
        with_gap.planner.inverse_dynamics.gap_embedding.weight.normal_()
    same = (frame_a[:1].expand(3, -1, -1, -1), frame_b[:1].expand(3, -1, -1, -1), state[:1].expand(3, -1))
    moved = with_gap.planner.inverse_dynamics(*same, gap)  # one pair, three gaps: only the gap tells the rows apart
    assert not torch.allclose(moved[0], moved[1]) or not torch.allclose(moved[1], moved[2])
    with pytest.raises(ValueError, match="idm_gap_input.*idm_goal_gap >= 2"):
        make_policy(idm_gap_input=True)


def test_idm_keypoints_continue_a_saved_checkpoint_through_the_config(tmp_path):
    """`--policy.path=... --policy.idm_keypoints=K` on a checkpoint trained without them: same actions at first."""
    plain = make_policy(plan_frames=4, frame_stride=3, idm_backbone="small_cnn")
    plain.save_pretrained(tmp_path)
    config = RoboDreamerConfig.from_pretrained(tmp_path)
    config.idm_keypoints = 8
    located = RoboDreamerPolicy.from_pretrained(tmp_path, config=config)
    plain.eval()
    assert located.planner.inverse_dynamics.keypoints is not None
    frame_a, frame_b, state = torch.rand(3, 3, 16, 16) * 2 - 1, torch.rand(3, 3, 16, 16) * 2 - 1, torch.rand(3, 4)
    torch.testing.assert_close(located.planner.inverse_dynamics(frame_a, frame_b, state),
                               plain.planner.inverse_dynamics(frame_a, frame_b, state))
    with pytest.raises(ValueError, match="idm_keypoints.*small_cnn"):
        make_policy(idm_keypoints=8, idm_backbone="resnet18")


def test_idm_instruction_reads_each_rows_instruction_in_training_and_in_the_tracked_loop(monkeypatch):
    policy = make_policy(plan_frames=4, frame_stride=3, replan_every=6, track_plan=True, idm_backbone="small_cnn",
                         idm_instruction=True)
    idm = policy.planner.inverse_dynamics
    read, original = [], idm.forward
    monkeypatch.setattr(idm, "forward", lambda a, b, s, g=None, i=None: read.append(i) or original(a, b, s, g, i))
    k = 4
    frames = torch.rand(2, k + 1, 3, 16, 16) * 2 - 1
    loss = policy.planner.inverse_dynamics_loss(frames, torch.rand(2, k + 1, 4), torch.rand(2, k * 3, 4), None,
                                                instructions=["push red block near blue block", "pick red block"])
    assert torch.isfinite(loss)
    assert read[-1] == ["push red block near blue block"] * k + ["pick red block"] * k  # each pair, its row's
    batch = training_batch(policy)
    policy.forward(batch)  # lerobot-train's path passes the batch's instructions
    assert read[-1] == [t for t in batch["task"] for _ in range(k)]
    obs = observation()
    policy.select_action(obs)
    assert read[-1] == list(obs["task"])  # the tracked loop reads the instruction of each environment
    with torch.no_grad():  # once trained, a push and a carry of the same frames differ
        idm.instruction_embedding.weight.normal_()
    a, b, s = torch.rand(1, 3, 16, 16).expand(2, -1, -1, -1), torch.rand(1, 3, 16, 16).expand(2, -1, -1, -1), torch.rand(1, 4).expand(2, -1)
    out = original(a, b, s, None, ["push red block near blue block", "move red block near blue block"])
    assert not torch.allclose(out[0], out[1])
    with pytest.raises(ValueError, match="reads the instruction"):
        original(a, b, s)


def test_medoid_plan_keeps_the_sample_the_others_agree_with():
    from lerobot_robodreamer.planner import medoid_plan

    torch.manual_seed(0)
    centre = torch.rand(2, 3, 2, 4, 4)  # (B, C, T, H, W)
    near = [centre + 0.05 * torch.randn_like(centre) for _ in range(3)]  # three plans that agree
    outlier = centre.flip(-1)  # a plan unlike the rest (another block moved)
    videos = torch.stack([near[0], outlier, near[1], near[2]])  # (N=4, B, ...)
    videos[:, 1] = videos[[1, 2, 0, 3], 1]  # row 1 has its outlier at sample 0
    chosen = medoid_plan(videos)
    assert chosen.shape == (2, 3, 2, 4, 4)
    for row in range(2):
        distances = [(chosen[row] - plan[row]).abs().max().item() for plan in near]
        assert min(distances) == 0.0, f"row {row} kept the outlier"
    assert torch.equal(medoid_plan(videos[:1]), videos[0])  # one sample: itself


def test_plan_samples_images_several_plans_in_one_batch_and_follows_their_medoid(monkeypatch):
    policy = make_policy(plan_samples=3)
    seen = []
    original = policy.planner.world_model.sample

    def recording(first_frame, instructions, components, *args, **kwargs):
        video = original(first_frame, instructions, components, *args, **kwargs)
        seen.append((list(instructions), video))
        return video

    monkeypatch.setattr(policy.planner.world_model, "sample", recording)
    actions = policy.predict_action_chunk(observation(), generator=torch.Generator().manual_seed(0))
    assert actions.shape == (2, 5, 4) and torch.isfinite(actions).all()
    (instructions, videos), = seen
    assert instructions == TASKS * 3 and videos.shape[0] == 6  # sample-major rows, one world-model call
    with pytest.raises(ValueError, match="plan_samples"):
        make_policy(plan_samples=2, plan_noise="episode")
    with pytest.raises(ValueError, match="plan_samples"):
        make_policy(plan_samples=0)


def test_a_stall_after_a_carry_opens_the_gripper_and_a_stall_while_grasping_does_not(monkeypatch):
    settings = dict(plan_frames=4, frame_stride=3, replan_every=12, track_plan=True, stall_replan_steps=3,
                    stall_replan_distance=0.1, stall_gripper_closed_above=0.0, stall_release_distance=1.0,
                    stall_release_gripper=-5.0)

    def run(states, **overrides):
        policy = make_policy(**{**settings, **overrides})
        monkeypatch.setattr(policy, "_follow_tracked_plan", lambda batch: torch.ones(2, 3, 4))  # always closed
        monkeypatch.setattr(policy, "predict_action_chunk", lambda batch, **kw: torch.ones(2, 3, 4))
        return torch.stack([policy.select_action({**observation(), OBS_STATE: s}) for s in states])  # (T, B, A)

    carry = [torch.tensor([[0.4 * min(t, 5), 0, 0, 0], [0, 0, 0, 0]], dtype=torch.float) for t in range(12)]
    actions = run(carry)  # row 0 carries 2.0 in 5 steps and then holds still; row 1 never moves
    opened = actions[:, :, -1] == -5.0
    assert opened[:, 0].any() and not opened[:, 1].any()  # both stall; only the carry is released
    first = int(opened[:, 0].float().argmax())
    assert opened[first:first + 3, 0].all() and (actions[:, :, :3] == 1).all()  # 3 steps open, the arm as planned
    held = run(carry, held_gripper={"move": 1.0})  # a verb with a held gripper command keeps it
    assert not (held[:, :, -1] == -5.0).any()
    with pytest.raises(ValueError, match="stall_release_distance"):
        make_policy(stall_release_distance=1.0)  # needs the stall re-plan
    with pytest.raises(ValueError, match="stall_release_gripper"):
        make_policy(**{**settings, "stall_release_gripper": 0.5})  # not an open command


def test_plan_select_grounding_follows_the_sample_whose_motion_its_grounding_maps_point_at(monkeypatch):
    import lerobot_robodreamer.planner as planner_module

    policy = make_policy(plan_samples=3, plan_select="grounding", grounding_channels=2, grounding_target="roles",
                         save_predicted_video=True)
    sampled, scored = [], []
    original_sample = policy.planner.world_model.sample
    original_agreement = planner_module.map_agreement

    def recording_sample(*args, **kwargs):
        sampled.append(original_sample(*args, **kwargs))
        return sampled[-1]

    def rigged_agreement(videos, frame, canvas):  # the real scores, then row 0 prefers sample 2 and row 1 sample 1
        scored.append((videos, canvas, original_agreement(videos, frame, canvas)))
        return torch.tensor([[0.1, 0.3], [0.2, 0.9], [0.8, 0.4]])

    monkeypatch.setattr(policy.planner.world_model, "sample", recording_sample)
    monkeypatch.setattr(planner_module, "map_agreement", rigged_agreement)
    policy.predict_action_chunk(observation(), generator=torch.Generator().manual_seed(0))
    (videos,), ((by_sample, canvas, real),) = sampled, scored
    assert by_sample.shape[:2] == (3, 2) and canvas.shape == (2, 2, 16, 16) and real.shape == (3, 2)
    assert ((canvas >= 0) & (canvas <= 1)).all() and ((real >= 0) & (real <= 1)).all()
    followed = policy.last_predicted_latents
    assert torch.equal(followed[0], videos[2 * 2 + 0]) and torch.equal(followed[1], videos[1 * 2 + 1])  # sample-major
    with pytest.raises(ValueError, match="plan_select"):
        make_policy(plan_samples=3, plan_select="grounding")  # no role maps to score with
    with pytest.raises(ValueError, match="plan_select"):
        make_policy(plan_samples=3, plan_select="best")


def test_plans_are_deterministic_for_a_fixed_generator():
    policy = make_policy()
    obs = observation()
    a = policy.predict_action_chunk(obs, generator=torch.Generator().manual_seed(3))
    b = policy.predict_action_chunk(obs, generator=torch.Generator().manual_seed(3))
    c = policy.predict_action_chunk(obs, generator=torch.Generator().manual_seed(4))
    assert a.shape == (2, 5, 4)
    assert torch.equal(a, b)
    assert not torch.equal(a, c)


def test_predicted_video_hook_for_lerobot_eval():
    policy = make_policy(save_predicted_video=True)
    policy.select_action(observation())
    plans = policy.last_predicted_latents
    assert plans.shape == (2, 3, 2, 16, 16)
    video = policy.decode_predicted_latents(torch.cat([plans, plans], dim=2))
    assert video.dtype.name == "uint8" and video.shape == (4, 128, 128, 3)


def test_monolithic_baseline_trains_and_plans():
    policy = make_policy(composition="monolithic")
    loss, _ = policy(training_batch(policy))
    assert torch.isfinite(loss)
    assert policy.select_action(observation()).shape == (2, 4)


def test_missing_camera_is_named():
    policy = make_policy()
    obs = observation()
    del obs[CAMERA]
    with pytest.raises(KeyError, match="observation.image"):
        policy.select_action(obs)


def test_wrong_image_size_is_named():
    policy = make_policy()
    obs = observation()
    obs[CAMERA] = torch.rand(2, 3, 32, 32)
    with pytest.raises(ValueError, match=r"observation.image has frames of shape \(3, 32, 32\).*\(3, 48, 48\)"):
        policy.select_action(obs)


def test_non_finite_state_is_named():
    policy = make_policy()
    obs = observation()
    obs[OBS_STATE][1, 2] = float("nan")
    with pytest.raises(ValueError, match="observation.state has non-finite"):
        policy.select_action(obs)


def test_empty_task_is_named():
    policy = make_policy()
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    obs = observation()
    obs["task"] = ["pick red block", "   "]
    with pytest.raises(ValueError, match=r"task\[1\]"):
        pre(obs)
    with pytest.raises(ValueError, match=r"task\[1\] is empty"):
        policy.select_action(obs)


def test_text_ngrams_reaches_the_world_models_text_encoder():
    encoder = make_policy(text_ngrams=2).planner.world_model.denoiser.text_encoder
    assert encoder.ngrams == 2 and make_policy().planner.world_model.denoiser.text_encoder.ngrams == 1


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="composition"):
        RoboDreamerConfig(device="cpu", composition="sum")
    with pytest.raises(ValueError, match="image_size"):
        RoboDreamerConfig(device="cpu", image_size=30)
    with pytest.raises(ValueError, match="replan_every"):
        RoboDreamerConfig(device="cpu", replan_every=100)
    with pytest.raises(ValueError, match="text_ngrams"):
        RoboDreamerConfig(device="cpu", text_ngrams=0)
    with pytest.raises(ValueError, match="idm_plan_noise"):
        RoboDreamerConfig(device="cpu", idm_plan_noise=-0.1)
    with pytest.raises(ValueError, match="image input feature"):
        RoboDreamerPolicy(RoboDreamerConfig(device="cpu", input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (4,))},
                                            output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))}))


# ---- multimodal goals (paper section 4.3) ---------------------------------------------------------------
GOALS = ("goal_image", "goal_sketch")


def goal_policy(**overrides) -> RoboDreamerPolicy:
    return make_policy(goal_modalities=GOALS, use_perceiver=True, perceiver_latents=4, perceiver_layers=1,
                       image_condition_channels=(8, 8), **overrides)


def goal_training_batch(policy, batch=2):
    """The camera and state with one more entry, the episode's last frame (what the clamped offset loads)."""
    b = training_batch(policy, batch)
    k = policy.config.plan_frames
    b[CAMERA] = torch.rand(batch, k + 2, 3, 48, 48)
    b[OBS_STATE] = torch.rand(batch, k + 2, 4)
    return b


def test_goal_modalities_add_one_clamped_delta_index_and_defaults_do_not():
    assert make_policy().config.observation_delta_indices == [0, 3, 6]
    cfg = goal_policy().config
    assert cfg.observation_delta_indices == [0, 3, 6, cfg.goal_frame_offset]
    features = {CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 48, 48)), OBS_STATE: PolicyFeature(FeatureType.STATE, (4,)),
                "observation.goal_image": PolicyFeature(FeatureType.VISUAL, (3, 48, 48))}
    from_feature = goal_policy(goal_image_source="feature", input_features=features).config
    assert from_feature.observation_delta_indices == [0, 3, 6]  # a dataset-time goal feature needs no offset
    assert from_feature.camera_key == CAMERA  # the goal image is never taken for the camera


def test_goal_token_norm_reaches_the_goal_encoder_and_an_old_checkpoint_keeps_its_own(tmp_path):
    """New configs normalise the goal tokens; a checkpoint saved with goal_token_norm=false loads that way,
    and the flag adds no parameters (checkpoints from before it still load strictly)."""
    image = torch.rand(2, 3, 16, 16) * 2 - 1
    normed = goal_policy()
    assert normed.config.goal_token_norm
    tokens = normed.planner.world_model.denoiser.goal_encoder(image, "goal_image")[0]
    torch.testing.assert_close(tokens.std(-1, unbiased=False), torch.ones(tokens.shape[:2]), atol=1e-3, rtol=0)
    old = goal_policy(goal_token_norm=False)
    assert set(old.state_dict()) == set(normed.state_dict())
    old.save_pretrained(tmp_path)
    loaded = RoboDreamerPolicy.from_pretrained(tmp_path)
    assert loaded.config.goal_token_norm is False
    encoder = loaded.planner.world_model.denoiser.goal_encoder
    torch.testing.assert_close(encoder(image, "goal_image")[0], encoder.backbone(image) + encoder.modality_embedding[0])


def test_goal_image_channels_reach_the_unet_from_a_training_batch(monkeypatch):
    policy = goal_policy(goal_image_channels=True, goal_condition_prob=1.0, goal_only_prob=1.0)  # goals only
    unet = policy.planner.world_model.denoiser.unet
    assert unet.cfg.goal_channels == 3 and goal_policy().planner.world_model.denoiser.unet.cfg.goal_channels == 0
    assert unet.stem.spatial.weight.shape[1] == 9  # noisy frame, current frame, goal
    seen = []
    forward = unet.forward
    monkeypatch.setattr(unet, "forward", lambda *a, **k: (seen.append(k.get("goal_image")), forward(*a, **k))[1])
    batch = goal_training_batch(policy)
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss) and seen and seen[0] is not None
    goal = prepare_frames(batch[CAMERA][:, -1], policy.config.image_size)  # the episode's last frame, in [-1, 1]
    images = seen[0].view(-1, 3, *goal.shape[-2:])
    assert any(torch.allclose(img, goal[b]) for img in images for b in range(len(goal)))  # the goal image itself
    with pytest.raises(ValueError, match="goal_image_channels=true needs goal_modalities"):
        make_policy(goal_image_channels=True)


def test_the_clamped_offset_loads_the_episodes_last_frame_from_a_lerobot_dataset(synthetic_dataset):
    """LeRobot 0.6.1 clamps out-of-episode indices to the episode's last frame (and flags them as padding)."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    cfg = goal_policy().config
    meta = LeRobotDatasetMetadata("local/synthetic", root=synthetic_dataset)
    dataset = LeRobotDataset("local/synthetic", root=synthetic_dataset,
                             delta_timestamps=resolve_delta_timestamps(cfg, meta), episodes=[1])
    plain = LeRobotDataset("local/synthetic", root=synthetic_dataset, episodes=[1])
    item = dataset[2]
    assert item[CAMERA].shape[0] == cfg.plan_frames + 2
    torch.testing.assert_close(item[CAMERA][-1], plain[len(plain) - 1][CAMERA])  # the episode's final frame
    assert item[f"{CAMERA}_is_pad"].tolist() == [False, False, False, True]
    torch.testing.assert_close(item[OBS_STATE][-1], plain[len(plain) - 1][OBS_STATE])


def test_goal_steps_give_the_last_frame_and_its_exact_canny_sketch():
    import cv2
    import numpy as np

    policy = goal_policy(sketch_canny_low=50, sketch_canny_high=150)
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    batch = goal_training_batch(policy)
    batch[CAMERA] = (batch[CAMERA] * 255).round() / 255  # frames decoded from uint8, as a dataset gives them
    out = pre(batch)
    goal = out["robodreamer_goal_image"]
    torch.testing.assert_close(goal, batch[CAMERA][:, -1])
    for b in range(2):
        rgb = (goal[b].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        assert np.array_equal((out["robodreamer_goal_sketch"][b, 0].numpy() * 255).astype(np.uint8), cv2.Canny(rgb, 50, 150))
    # inference: an explicit goal image (our key, or lerobot-eval's name for an env camera "goal_image")
    for key in ("observation.goal_image", "observation.images.goal_image"):
        obs = {**observation(), key: torch.rand(2, 3, 40, 40)}
        torch.testing.assert_close(pre(obs)["robodreamer_goal_image"], obs[key])
    assert "robodreamer_goal_image" not in pre(observation())  # no goal image: nothing added
    # the default pipeline has no goal steps at all
    default_pre, _ = make_robodreamer_pre_post_processors(make_policy().config)
    assert not any("Goal" in type(s).__name__ for s in default_pre.steps)


def test_goal_steps_round_trip_through_a_saved_pipeline(tmp_path):
    from lerobot.processor import PolicyProcessorPipeline

    policy = goal_policy()
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    pre.save_pretrained(tmp_path)
    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    names = [type(s).__name__ for s in loaded.steps]
    assert "GoalImageProcessorStep" in names and "GoalSketchProcessorStep" in names
    obs = {**observation(), "observation.goal_image": torch.rand(2, 3, 48, 48)}
    torch.testing.assert_close(loaded(obs)["robodreamer_goal_sketch"], pre(obs)["robodreamer_goal_sketch"])


def test_goal_policy_trains_and_plans_with_and_without_a_goal_image(monkeypatch):
    policy = goal_policy()
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    loss, info = policy(pre(goal_training_batch(policy)))
    loss.backward()
    assert torch.isfinite(loss) and "goal_conditions_per_sample" in info
    with pytest.raises(ValueError, match=r"\(B, 4, C, H, W\).*goal image"):
        policy(training_batch(policy))  # the goal frame is missing
    wm = policy.planner.world_model
    seen = []
    sample = wm.sample
    monkeypatch.setattr(wm, "sample", lambda *a, **kw: (seen.append((sorted(kw["goals"] or {}), kw["use_language"])),
                                                         sample(*a, **kw))[1])
    obs = observation()
    goal_obs = {**obs, "observation.goal_image": torch.rand(2, 3, 48, 48)}
    assert policy.predict_action_chunk(pre(obs)).shape == (2, 5, 4)
    assert policy.predict_action_chunk(pre(goal_obs)).shape == (2, 5, 4)
    policy.config.plan_with = ("goal_image",)  # image only
    assert policy.predict_action_chunk(pre(goal_obs)).shape == (2, 5, 4)
    policy.config.plan_with = ("language", "goal_sketch")
    assert policy.predict_action_chunk(pre(goal_obs)).shape == (2, 5, 4)
    assert seen == [([], True), (["goal_image", "goal_sketch"], True), (["goal_image"], False), (["goal_sketch"], True)]


def test_a_goal_image_is_ignored_by_a_policy_without_goal_modalities():
    policy = make_policy()
    obs = observation()
    a = policy.predict_action_chunk(obs, generator=torch.Generator().manual_seed(0))
    b = policy.predict_action_chunk({**obs, "observation.goal_image": torch.rand(2, 3, 48, 48)},
                                    generator=torch.Generator().manual_seed(0))
    assert torch.equal(a, b)


# ---- the super-resolution cascade -------------------------------------------------------------------------
def test_a_super_resolution_checkpoint_combines_with_a_base_checkpoint(tmp_path):
    stage = make_policy(image_size=32, cascade_resolutions=(16, 32), cascade_stage=1)
    loss, _ = stage(training_batch(stage))  # trained like any policy, at 32x32 from 16x16 inputs
    loss.backward()
    assert torch.isfinite(loss)
    stage.save_pretrained(tmp_path / "stage1")
    base = make_policy(save_predicted_video=True, super_resolution_paths=(str(tmp_path / "stage1"),))
    assert not any("stage" in k for k in base.state_dict()) and len(base.state_dict()) == len(make_policy().state_dict())
    actions = base.select_action(observation())
    assert actions.shape == (2, 4) and torch.isfinite(actions).all()
    assert base.last_predicted_latents.shape == (2, 3, 2, 32, 32)  # the stage-2 plan
    base.save_pretrained(tmp_path / "base")  # the base checkpoint stays a base checkpoint
    reloaded = RoboDreamerPolicy.from_pretrained(tmp_path / "base")
    assert reloaded.config.super_resolution_paths == (str(tmp_path / "stage1"),)
    assert reloaded.predict_action_chunk(observation()).shape == (2, 5, 4)
    wrong = make_policy(image_size=32, super_resolution_paths=(str(tmp_path / "stage1"),))
    with pytest.raises(ValueError, match="upsampled from 16x16"):
        wrong.select_action(observation())


def test_paper_extension_config_errors_name_the_field():
    with pytest.raises(ValueError, match="goal_modalities"):
        RoboDreamerConfig(device="cpu", goal_modalities=("depth",))
    with pytest.raises(ValueError, match="image_condition_encoder_path"):
        RoboDreamerConfig(device="cpu", goal_modalities=("goal_image",), image_condition_encoder="vae")
    with pytest.raises(ValueError, match="set image_size=64"):
        RoboDreamerConfig(device="cpu", cascade_resolutions=(32, 64), cascade_stage=1)
    with pytest.raises(ValueError, match="cascade_stage=1 needs cascade_resolutions"):
        RoboDreamerConfig(device="cpu", cascade_stage=1)
    with pytest.raises(ValueError, match="plan_with"):
        RoboDreamerConfig(device="cpu", plan_with=())


def test_string_tuple_overrides_of_a_saved_config_parse_like_on_the_training_cli(tmp_path):
    """lerobot-eval decodes overrides of a saved config in draccus' JSON mode: `[a,b]` must still be a list."""
    from lerobot.configs.policies import PreTrainedConfig

    make_policy().config.save_pretrained(tmp_path)
    cfg = PreTrainedConfig.from_pretrained(tmp_path, cli_overrides=[
        "--goal_modalities=[goal_image,goal_sketch]", "--plan_with=[language]", "--super_resolution_paths=[/a/b,/c/d]"])
    assert cfg.goal_modalities == GOALS and cfg.plan_with == ("language",)
    assert cfg.super_resolution_paths == ("/a/b", "/c/d")
    quoted = PreTrainedConfig.from_pretrained(tmp_path, cli_overrides=['--goal_modalities=["goal_image"]'])
    assert quoted.goal_modalities == ("goal_image",)


def test_grounding_channels_train_and_plan_through_the_policy():
    policy = make_policy(grounding_channels=2)
    assert policy.planner.world_model.has_grounding
    loss, info = policy.forward(training_batch(policy))
    assert "grounding_loss" in info and torch.isfinite(loss)
    loss.backward()
    assert policy.planner.world_model.denoiser.grounding.film.weight.grad is not None
    policy.eval()
    assert policy.select_action(observation()).shape == (2, 4)


# ---- plan_states (not in the paper): the world model also plans the robot state; a state IDM reads it ----
def test_the_unet_gains_state_channels_and_the_training_batch_trains_them():
    policy = make_policy(plan_states=True, train_parts=("world_model", "state_inverse_dynamics"))
    unet = policy.planner.world_model.denoiser.unet
    assert unet.out_conv.spatial.out_channels == 3 + 4  # the frame's channels, then the 4 state maps
    assert policy.planner.state_inverse_dynamics is not None
    batch = training_batch(policy)
    loss, info = policy.forward(batch)
    assert {"diffusion_loss", "state_loss", "state_idm_loss"} <= set(info) and torch.isfinite(loss)
    loss.backward()
    assert policy.planner.state_inverse_dynamics.inp.weight.grad.abs().sum() > 0
    assert unet.out_conv.spatial.weight.grad[3:].abs().sum() > 0  # the state outputs learn from the state loss
    assert all(p.grad is None for p in policy.planner.inverse_dynamics.parameters())  # not a train part
    del batch[OBS_STATE]
    with pytest.raises(KeyError, match="observation.state"):
        policy.forward(batch)


def test_the_state_maps_carry_the_states_and_the_planned_states_come_back():
    wm = make_policy(plan_states=True).planner.world_model
    states = torch.randn(2, 3, 4)  # the current state and two plan frames
    maps = wm.state_maps(states, 3, 5)
    assert maps.shape == (2, 4, 3, 5, 5)
    frames, back = wm.split_states(torch.cat([torch.zeros(2, 3, 2, 5, 5), maps[:, :, 1:]], 1))
    assert frames.shape == (2, 3, 2, 5, 5)
    torch.testing.assert_close(back, states[:, 1:])  # (B, T, S), in the normalised units they came in
    with pytest.raises(ValueError, match=r"states of shape \(B, 3, 4\)"):
        wm.state_maps(states[:, :2], 3, 5)
    with pytest.raises(ValueError, match=r"states of shape \(B, 1, 4\)"):  # sampling without the current state
        wm.sample(torch.zeros(2, 3, 16, 16), ["pick red block"] * 2, [["pick red block"]] * 2, 2, 2, 1.0)


def test_a_checkpoint_without_states_widens_into_one_that_plans_the_same_frames(tmp_path):
    """The new input channels start at zero and the new outputs at zero: the frames' plan is unchanged."""
    plain = make_policy()
    plain.save_pretrained(tmp_path)
    config = RoboDreamerConfig.from_pretrained(tmp_path)
    config.plan_states, config.train_parts = True, ("world_model", "state_inverse_dynamics")
    widened = RoboDreamerPolicy.from_pretrained(tmp_path, config=config)
    plain.eval()
    frame, state = torch.rand(2, 3, 16, 16) * 2 - 1, torch.randn(2, 4)
    tasks, comps = ["pick red block"] * 2, [["pick red block"]] * 2
    noise = torch.randn(2, 3, 2, 16, 16)
    before = plain.planner.world_model.sample(frame, tasks, comps, 2, 2, 1.0, noise=noise)
    after, planned = widened.planner.world_model.sample(frame, tasks, comps, 2, 2, 1.0, state=state,
                                                        noise=torch.cat([noise, torch.randn(2, 4, 2, 16, 16)], 1),
                                                        return_states=True)
    torch.testing.assert_close(after, before)
    assert planned.shape == (2, 2, 4) and torch.isfinite(planned).all()  # (B, T, S): learned in the stage


def test_act_from_states_reads_the_planned_state_of_the_tracked_plan_frame(monkeypatch):
    policy = make_policy(plan_frames=4, frame_stride=3, replan_every=12, track_plan=True, plan_lookahead=1,
                         plan_states=True, act_from="states")
    reads = []
    original = policy.planner.state_inverse_dynamics.forward
    monkeypatch.setattr(policy.planner.state_inverse_dynamics, "forward",
                        lambda s, t, g=None: reads.append((s.clone(), t.clone(), g.tolist())) or original(s, t, g))
    observations = [observation() for _ in range(12)]
    for obs in observations:
        assert policy.select_action(obs).shape == (2, 4)
    planned = policy._tracked_states
    assert planned.shape == (2, 4, 4) and len(reads) == 4
    for (state, target, gap), step, frame in zip(reads, (0, 3, 6, 9), (1, 2, 3, 3)):
        torch.testing.assert_close(state, observations[step][OBS_STATE])  # the real state
        torch.testing.assert_close(target, planned[:, frame])  # the plan's state lookahead frames on
    assert [g[0] for *_, g in reads] == [2, 2, 2, 1]


def test_the_state_idm_learns_actions_from_state_pairs():
    """A proportional controller's actions are a function of (state, state g frames on): the MLP can fit it."""
    torch.manual_seed(0)
    policy = make_policy(plan_frames=4, frame_stride=3, plan_states=True, idm_goal_gap=2,
                         train_parts=("state_inverse_dynamics",))
    planner = policy.planner
    optim = torch.optim.Adam(planner.state_inverse_dynamics.parameters(), lr=3e-3)

    def batch():
        # one action per 3-step chunk, moving the state by a tenth of itself per step
        steps = (torch.rand(16, 4, 4) * 2 - 1).repeat_interleave(3, dim=1)  # (B, K * stride, A)
        states = torch.cat([torch.zeros(16, 1, 4), 0.1 * steps.cumsum(1)], 1)[:, ::3]  # (B, K+1, S) every 3 steps
        return states, steps

    first = planner.state_inverse_dynamics_loss(*batch(), None, max_goal_gap=1).item()
    for _ in range(300):
        loss = planner.state_inverse_dynamics_loss(*batch(), None, max_goal_gap=1)
        optim.zero_grad()
        loss.backward()
        optim.step()
    assert loss.item() < 0.1 * first


def test_plan_states_fields_are_checked():
    with pytest.raises(ValueError, match="state_inverse_dynamics.*plan_states=true"):
        make_policy(train_parts=("world_model", "state_inverse_dynamics"))
    with pytest.raises(ValueError, match="act_from"):
        make_policy(plan_states=True, act_from="states")  # without track_plan
    with pytest.raises(ValueError, match="act_from"):
        make_policy(act_from="pixels")
    with pytest.raises(ValueError, match="plan_states supports neither"):
        make_policy(plan_states=True, goal_modalities=("goal_image",), goal_image_channels=True)


def test_plan_samples_keep_the_medoids_states():
    policy = make_policy(plan_states=True, plan_samples=3)
    frame = prepare_frames(observation()[CAMERA], 16)
    actions, video, states = policy.planner.plan(frame, torch.randn(2, 4), ["pick red block"] * 2,
                                                 [["pick red block"]] * 2, 3, 2, 2, 1.0, samples=3)
    assert video.shape == (2, 3, 2, 16, 16) and states.shape == (2, 2, 4) and actions.shape == (2, 3, 4)


def test_plan_select_verifier_scores_every_sample_with_its_components_and_follows_the_best(monkeypatch):
    from lerobot_policy_robodreamer.processor_robodreamer import parse_cached
    from lerobot_robodreamer.plan_verifier import PlanVerifier

    assert make_policy().planner.verifier is None  # built only when the config chooses by it
    policy = make_policy(plan_samples=3, plan_select="verifier", verifier_width=8, verifier_dim=16,
                         save_predicted_video=True)
    verifier = policy.planner.verifier
    assert isinstance(verifier, PlanVerifier) and verifier.convs[0].out_channels == 8
    sampled, scored = [], []
    original_sample, original_score = policy.planner.world_model.sample, verifier.score

    def recording_sample(*args, **kwargs):
        sampled.append(original_sample(*args, **kwargs))
        return sampled[-1]

    def rigged_score(first, videos, components):  # the real scores, then row 0 prefers sample 1 and row 1 sample 2
        scored.append((videos, components, original_score(first, videos, components)))
        return torch.tensor([[-3.0, -2.0], [-0.1, -5.0], [-1.0, -0.5]])

    monkeypatch.setattr(policy.planner.world_model, "sample", recording_sample)
    monkeypatch.setattr(verifier, "score", rigged_score)
    policy.predict_action_chunk(observation(), generator=torch.Generator().manual_seed(0))
    (videos,), ((by_sample, components, real),) = sampled, scored
    assert by_sample.shape[:2] == (3, 2) and real.shape == (3, 2) and (real <= 0).all()
    assert components == [list(parse_cached(t)) for t in TASKS]
    followed = policy.last_predicted_latents
    assert torch.equal(followed[0], videos[1 * 2 + 0]) and torch.equal(followed[1], videos[2 * 2 + 1])  # sample-major
    with pytest.raises(ValueError, match="verifier_width must be a multiple of 8"):
        make_policy(plan_select="verifier", verifier_width=12)
