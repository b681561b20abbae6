"""Another Open X-Embodiment dataset with RT-1-style episodes is converted by adding a mapping: here one
with other key names, the instruction outside `observation`, and arm + gripper packed in one action tensor
whose gripper is absolute with 1 = open (Bridge-like)."""

from __future__ import annotations

import numpy as np
from lerobot.utils.constants import ACTION, OBS_STATE
from rt1_helpers import TINY_IMAGE, load_dataset, run_convert, tiny_episode

from lerobot_robodreamer_converters.mapping import RLDSMapping, StepPart
from lerobot_robodreamer_converters.testing import features_json, image_spec, tensor_spec, text_spec, write_tfds_dataset

OTHER = RLDSMapping(
    name="other_robot",
    tfds_name="other_robot_dataset",
    image_key="steps/observation/rgb",
    instruction_key="steps/language_instruction",
    state_parts=(StepPart("steps/observation/state", ("x", "y", "z", "roll", "pitch", "yaw", "gripper")),),
    action_parts=(StepPart("steps/action", ("dx", "dy", "dz", "droll", "dpitch", "dyaw"), offset=0),),
    gripper_action=StepPart("steps/action", ("gripper_target_closed",), offset=6),
    gripper_convention="absolute_open",
    fps=5,
    robot_type="other_arm",
)


def other_episode(index: int) -> dict:
    rt1 = tiny_episode(index)  # reuse its frames and text; give it the other dataset's keys and layout
    num_steps = len(rt1["steps/observation/image"])
    action = np.random.default_rng(index).normal(size=(num_steps, 7)).astype(np.float32)
    action[:, 6] = [1, 1, 0, 0][:num_steps]  # absolute, 1 = open
    return {
        "steps/observation/rgb": rt1["steps/observation/image"],
        "steps/language_instruction": rt1["steps/observation/natural_language_instruction"],
        "steps/observation/state": np.arange(num_steps * 7, dtype=np.float32).reshape(num_steps, 7),
        "steps/action": action,
    }


def test_converted_by_a_mapping(tmp_path):
    spec = features_json(
        {
            "steps/observation/rgb": image_spec(TINY_IMAGE),
            "steps/language_instruction": text_spec(),
            "steps/observation/state": tensor_spec("float32", 7),
            "steps/action": tensor_spec("float32", 7),
        }
    )
    episodes = [other_episode(i) for i in range(2)]
    root = write_tfds_dataset(
        tmp_path / "other_robot_dataset" / "1.0.0", [episodes], features=spec, name="other_robot_dataset"
    )
    run_convert(root, tmp_path / "out", mapping=OTHER)
    dataset = load_dataset(tmp_path / "out")
    assert (dataset.num_episodes, dataset.fps, dataset.meta.robot_type) == (2, 5, "other_arm")
    assert dataset.meta.features[ACTION]["names"][-1] == "gripper_target_closed"
    actions = np.asarray(dataset.hf_dataset[ACTION])[:4]
    np.testing.assert_array_equal(actions[:, :6], episodes[0]["steps/action"][:, :6])
    np.testing.assert_array_equal(actions[:, 6], [0, 0, 1, 1])  # stored as closedness: 1 - open
    np.testing.assert_array_equal(np.asarray(dataset.hf_dataset[OBS_STATE])[:4], episodes[0]["steps/observation/state"])
