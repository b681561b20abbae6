import numpy as np
import pytest
import torch

from lerobot_robodreamer.gripper_prior import constant_gripper_verbs, hold_gripper, instruction_verb, task_verb


def test_the_verb_is_the_first_word_of_the_first_component():
    assert instruction_verb(["push red block", "near blue block"]) == "push"
    assert instruction_verb([]) is None
    assert task_verb("push red block near blue block") == "push"
    assert task_verb("pick blue block from bowl") == "pick"


def test_only_verbs_holding_one_gripper_command_are_found():
    rng = np.random.default_rng(0)
    push = np.ones(500)  # closed in every step
    move = rng.choice([-1.0, 1.0], 500)  # opens and closes
    almost = np.r_[np.ones(497), -np.ones(3)]  # one command in 99.4 % of the steps
    gripper = np.r_[push, move, almost, np.ones(20)]
    verbs = ["push"] * 500 + ["move"] * 500 + ["put"] * 500 + ["pick"] * 20  # pick: too few steps to tell
    assert constant_gripper_verbs(gripper, verbs) == {"push": 1.0}
    assert constant_gripper_verbs(gripper, verbs, min_fraction=0.99) == {"push": 1.0, "put": 1.0}
    with pytest.raises(ValueError, match="one verb per step"):
        constant_gripper_verbs(gripper, verbs[:-1])
    with pytest.raises(ValueError, match="min_fraction"):
        constant_gripper_verbs(gripper, verbs, min_fraction=0.3)


def test_hold_gripper_sets_the_last_dimension_of_the_held_rows_only():
    actions = torch.zeros(3, 2, 4)
    held = hold_gripper(actions, ["push", "move", None], {"push": 0.7})
    assert held[0, :, -1].tolist() == pytest.approx([0.7, 0.7])
    assert held[0, :, :-1].abs().sum() == 0 and held[1:].abs().sum() == 0
    assert actions.abs().sum() == 0  # the input is not written
    assert hold_gripper(actions, ["move"] * 3, {}) is actions
    with pytest.raises(ValueError, match="batch of 3"):
        hold_gripper(actions, ["push"], {"push": 0.7})
