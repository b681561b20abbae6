"""The policy's own behaviour: action queue and re-planning, imagined videos, input errors."""

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_policy_robodreamer import RoboDreamerConfig, RoboDreamerPolicy, make_robodreamer_pre_post_processors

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


def test_forward_reports_both_losses_and_backpropagates():
    policy = make_policy()
    pre, _ = make_robodreamer_pre_post_processors(policy.config)
    loss, info = policy(pre(training_batch(policy)))
    loss.backward()
    assert {"diffusion_loss", "idm_loss"} <= set(info)
    assert torch.isfinite(loss)


def test_padded_actions_do_not_count_in_the_idm_loss():
    policy = make_policy()
    batch = training_batch(policy)
    batch[f"{ACTION}_is_pad"][:, 3:] = True
    frames = torch.rand(2, 3, 3, 16, 16) * 2 - 1
    a = policy.planner.inverse_dynamics_loss(frames, batch[OBS_STATE], batch[ACTION], batch[f"{ACTION}_is_pad"])
    batch[ACTION][:, 3:] = 1e6
    b = policy.planner.inverse_dynamics_loss(frames, batch[OBS_STATE], batch[ACTION], batch[f"{ACTION}_is_pad"])
    torch.testing.assert_close(a, b)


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


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="composition"):
        RoboDreamerConfig(device="cpu", composition="sum")
    with pytest.raises(ValueError, match="image_size"):
        RoboDreamerConfig(device="cpu", image_size=30)
    with pytest.raises(ValueError, match="replan_every"):
        RoboDreamerConfig(device="cpu", replan_every=100)
    with pytest.raises(ValueError, match="image input feature"):
        RoboDreamerPolicy(RoboDreamerConfig(device="cpu", input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (4,))},
                                            output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))}))
