"""End to end through LeRobot's own CLI: train a few steps, checkpoint, reload, act."""

import pytest
import torch



@pytest.mark.slow
def test_checkpoint_has_the_lerobot_files(trained_checkpoint):
    names = {p.name for p in trained_checkpoint.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
            "policy_postprocessor.json"} <= names


@pytest.mark.slow
def test_reloaded_checkpoint_is_identical_and_acts_for_a_batch_of_two(trained_checkpoint):
    import lerobot_policy_robodreamer  # noqa: F401  (registers the plugin in this process)
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.utils.constants import OBS_STATE
    from safetensors.torch import load_file

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    policy = RoboDreamerPolicy.from_pretrained(trained_checkpoint)
    saved = load_file(trained_checkpoint / "model.safetensors")
    state = policy.state_dict()
    assert set(saved) <= set(state)
    for key, value in saved.items():
        assert torch.equal(state[key], value), key
    # EMA buffers travel with the checkpoint (sampling reads them)
    assert any(k.startswith("planner.world_model.ema.") for k in saved)

    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(trained_checkpoint))
    assert any(type(s).__name__ == "ParseTaskProcessorStep" for s in pre.steps)
    obs = {
        "observation.image": torch.rand(2, 3, 32, 32),
        OBS_STATE: torch.rand(2, 4),
        "task": ["move red block near blue block", "pick red block"],
    }
    policy.reset()
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (2, 4)
    assert torch.isfinite(action).all()
