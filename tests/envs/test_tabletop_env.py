"""The gymnasium env: determinism, spaces, units, errors, goal rendering, registration, import-lightness, grasping."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from lerobot_robodreamer.envs import GYM_ID
from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
from lerobot_robodreamer.envs.split import load_split
from lerobot_robodreamer.envs.world import BLOCK_HALF

TEXT = "move red block near blue block"


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [(obs["pixels"].copy(), obs["agent_pos"].copy())]
    for a in actions:
        obs, *_ = env.step(a)
        out.append((obs["pixels"].copy(), obs["agent_pos"].copy()))
    return out, {k: v.copy() for k, v in env.scene_state().positions.items()}


def test_same_seed_same_pixels_and_states():
    actions = np.random.default_rng(0).uniform(-1, 1, size=(6, 4)).astype(np.float32)
    a, b = RoboDreamerTabletopEnv(task=TEXT), RoboDreamerTabletopEnv(task=TEXT)
    (frames_a, pos_a), (frames_b, pos_b) = rollout(a, 7, actions), rollout(b, 7, actions)
    for (pa, sa), (pb, sb) in zip(frames_a, frames_b, strict=True):
        np.testing.assert_array_equal(pa, pb)
        np.testing.assert_array_equal(sa, sb)
    for k in pos_a:
        np.testing.assert_array_equal(pos_a[k], pos_b[k])
    # the same env reset again with the seed reproduces it too; another seed gives another layout
    again, _ = rollout(a, 7, actions[:1])
    np.testing.assert_array_equal(again[0][0], frames_a[0][0])
    other, _ = rollout(a, 8, [])
    assert not np.array_equal(other[0][0], frames_a[0][0])


def test_spaces_units_and_metadata():
    env = RoboDreamerTabletopEnv(task=TEXT, image_size=32)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["pixels"].shape == (32, 32, 3) and obs["pixels"].dtype == np.uint8
    assert obs["agent_pos"].dtype == np.float32 and obs["agent_pos"][3] == 0.0  # starts open
    assert info == {"is_success": False}
    assert env.metadata["render_fps"] == 10 and env._max_episode_steps == 80
    assert env.task_description == env.task == TEXT
    start = obs["agent_pos"][:3].copy()
    obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0, -0.5, 1.0], np.float32))
    np.testing.assert_allclose(obs["agent_pos"][:3] - start, [0.04, 0.0, -0.02], atol=1e-5)  # 0.04 m/step
    assert obs["agent_pos"][3] > 0.5  # closed command -> fingers closing
    assert set(info) == {"is_success"} and reward == 0.0 and not terminated and not truncated
    assert env.render().shape == (32, 32, 3)


def test_truncation_at_episode_length():
    env = RoboDreamerTabletopEnv(task=TEXT, episode_length=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(4, np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_split_task_draws_the_instruction_from_the_seed():
    env = RoboDreamerTabletopEnv(task="test_unseen")
    seen = set()
    for seed in range(6):
        env.reset(seed=seed)
        seen.add(env.task_description)
        first = env.task_description
        env.reset(seed=seed)
        assert env.task_description == first
    assert seen <= set(load_split()["test_unseen"]) and len(seen) > 1
    env.reset(seed=0, options={"instruction": "pick red block"})
    assert env.task_description == "pick red block"


@pytest.mark.parametrize("action", [np.zeros(3), np.zeros((1, 4)), np.zeros(5)])
def test_wrong_action_shape(action):
    env = RoboDreamerTabletopEnv(task=TEXT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step(action)


def test_non_finite_action():
    env = RoboDreamerTabletopEnv(task=TEXT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0, 0, 0]))


def test_layout_seed_instruction_gives_colour_swapped_instructions_their_own_layouts():
    swapped = ("move red block near yellow block", "move green block near blue block")

    def geometry(text, layout_seed, seed=1000):
        env = RoboDreamerTabletopEnv(task=text, layout_seed=layout_seed)
        env.reset(seed=seed)
        ins, positions = env.instruction, env.scene_state().positions
        env.close()
        return np.r_[positions[ins.obj][:2], positions[ins.ref][:2]]

    # the recorded benchmark: one seed, one geometry for the template, whichever colours it names
    np.testing.assert_allclose(geometry(swapped[0], "episode"), geometry(swapped[1], "episode"), atol=1e-3)
    own = [geometry(text, "instruction") for text in swapped]
    assert np.abs(own[0] - own[1]).max() > 0.01
    np.testing.assert_array_equal(own[0], geometry(swapped[0], "instruction"))  # still a function of the seed
    assert np.abs(own[0] - geometry(swapped[0], "instruction", seed=1001)).max() > 0.01
    env = RoboDreamerTabletopEnv(task=swapped[0], layout_seed="instruction")
    obs, info = env.reset(seed=3, options={"goal_image": True})  # the goal's expert rollout replays this layout
    assert not np.array_equal(info["goal_image"], obs["pixels"])
    np.testing.assert_array_equal(env.render_goal(), info["goal_image"])
    shared = RoboDreamerTabletopEnv(task=swapped[0])
    assert not np.array_equal(shared.reset(seed=3, options={"goal_image": True})[1]["goal_image"], info["goal_image"])


@pytest.mark.parametrize("kwargs, match", [
    ({"task": TEXT, "layout_seed": "random"}, "layout_seed='random'"),
    ({"task": TEXT, "grasp_rule": "magnet"}, "grasp_rule='magnet'"),
    ({"task": "fly red block home"}, "Unknown tabletop instruction"),
    ({"task": "validation"}, "Unknown split name 'validation'"),
    ({"task": TEXT, "n_distractors": 4}, "n_distractors=4"),  # more blocks than fit
    ({"task": TEXT, "image_size": 4}, "image_size=4"),
    ({"task": TEXT, "render_mode": "human"}, "render_mode='human'"),
])
def test_bad_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RoboDreamerTabletopEnv(**kwargs)


def test_distractors_add_blocks():
    env = RoboDreamerTabletopEnv(task=TEXT, n_distractors=3)
    env.reset(seed=1)
    positions = env.scene_state().positions
    assert len(positions) == 7 and "purple" in positions
    assert all(abs(p[2] - BLOCK_HALF) < 0.005 for p in positions.values())


def test_goal_image_is_the_experts_last_frame():
    env = RoboDreamerTabletopEnv(task=TEXT)
    obs, info = env.reset(seed=3, options={"goal_image": True})
    goal = info["goal_image"]
    assert goal.shape == obs["pixels"].shape and not np.array_equal(goal, obs["pixels"])
    np.testing.assert_array_equal(env.render_goal(), goal)  # deterministic
    np.testing.assert_array_equal(env.render(), obs["pixels"])  # the env itself was not advanced


def test_gym_make():
    env = gym.make(f"lerobot_robodreamer.envs:{GYM_ID}", task=TEXT, image_size=32, episode_length=2)
    obs, info = env.reset(seed=0)
    assert obs["pixels"].shape == (32, 32, 3) and "is_success" in info
    assert not env.step(env.action_space.sample())[3]
    assert env.step(env.action_space.sample())[3]  # truncated by the env's own episode_length
    env.close()


def test_config_module_is_import_light():
    code = (
        "import sys, lerobot_robodreamer.envs.lerobot_config as c;"
        "assert 'mujoco' not in sys.modules, 'mujoco imported';"
        "assert 'lerobot_robodreamer.envs.env' not in sys.modules;"
        "from lerobot.envs.configs import EnvConfig;"
        "assert EnvConfig.get_choice_class('robodreamer_tabletop') is c.RoboDreamerTabletopEnvConfig"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def _drive(env, target, steps, close):
    """Step the TCP towards `target` (m) with the gripper closed or open; True as soon as a block is welded."""
    for _ in range(steps):
        move = np.clip((np.asarray(target) - env.tcp) / env.max_displacement, -1, 1)
        env.step(np.r_[move, 1.0 if close else -1.0].astype(np.float32))
        if env.grasped is not None:
            return True
    return False


@pytest.mark.parametrize("rule, welded", [("inner_faces", False), ("open_gap", True)])
def test_a_closed_paddle_pushed_into_a_block_holds_it_only_under_the_old_rule(rule, welded):
    """Pushing with the fingers closed along their closing axis: the block touches both closed fingers from outside.
    The old rule welded it (and a lift then failed the push); between-the-inner-faces does not."""
    env = RoboDreamerTabletopEnv(task="push red block near blue block", image_size=32, grasp_rule=rule,
                                 terminate_on_success=False)
    env.reset(seed=1)
    block = env.scene_state().positions["red"].copy()
    behind = block - np.r_[0.1, 0, 0]
    assert not _drive(env, np.r_[behind[:2], 0.15], 10, close=True)
    assert not _drive(env, np.r_[behind[:2], 0.045], 10, close=True)
    assert _drive(env, np.r_[block[:2], 0.045], 30, close=True) is welded
    env.close()


@pytest.mark.parametrize("rule", ["inner_faces", "open_gap"])
def test_fingers_closing_around_a_block_grasp_it_under_both_rules(rule):
    env = RoboDreamerTabletopEnv(task=TEXT, image_size=32, grasp_rule=rule, terminate_on_success=False)
    env.reset(seed=1)
    block = env.scene_state().positions["red"].copy()
    assert not _drive(env, np.r_[block[:2], 0.15], 10, close=False)
    assert not _drive(env, np.r_[block[:2], block[2]], 10, close=False)  # open, around the block
    assert _drive(env, np.r_[block[:2], block[2]], 10, close=True) and env.grasped == "red"
    env.close()
