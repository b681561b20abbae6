"""The scripted expert solves a sample of every template, quickly."""

import numpy as np
import pytest
from tabletop_helpers import EPISODES_PER_TEMPLATE, by_template

MAX_EXPERT_STEPS = 50  # the benchmark promises short tasks


def test_every_template_is_sampled(expert_rollouts):
    assert {r["template"] for r in expert_rollouts} == set(by_template())
    assert len(expert_rollouts) == EPISODES_PER_TEMPLATE * len(by_template())


def test_expert_solves_each_template(expert_rollouts):
    failures = [(r["instruction"].text, r["steps"]) for r in expert_rollouts if not r["success"]]
    assert not failures


def test_expert_is_short(expert_rollouts):
    longest = max(expert_rollouts, key=lambda r: r["steps"])
    assert longest["steps"] <= MAX_EXPERT_STEPS, (longest["instruction"].text, longest["steps"])


def _perturbed_episode(env, seed: int, random_steps: int, rng) -> bool:
    """Random actions for `random_steps`, then a fresh expert for the rest of the episode: success?"""
    from lerobot_robodreamer.envs.expert import ScriptedExpert

    env.reset(seed=seed)
    for _ in range(random_steps):
        env.step(rng.uniform(-1, 1, 4).astype(np.float32))
    expert = ScriptedExpert(env)
    for _ in range(env._max_episode_steps - random_steps):
        if env.step(expert.act())[4]["is_success"]:
            return True
    return False


def test_expert_recovers_from_random_actions():
    """The expert reads its phase from the state, so random actions first (a perturbed start, or a learned
    policy that drifted) do not stop it: the oracle plans are the continuation from wherever things are."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    env = RoboDreamerTabletopEnv(task="train", image_size=32)
    rng = np.random.default_rng(0)
    wins = [_perturbed_episode(env, 30_000 + i, 4 + i % 12, rng) for i in range(24)]
    env.close()
    assert sum(wins) >= 23, f"{sum(wins)}/24 perturbed episodes solved"


def test_a_fresh_expert_continues_a_carry_midway():
    """Handed a state where the block is already held and lifted, a new expert travels on: it does not go
    back to approaching the block (the old expert's phase came from its own past actions)."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.expert import ScriptedExpert

    env = RoboDreamerTabletopEnv(task="move red block near blue block", image_size=32)
    env.reset(seed=5)
    expert = ScriptedExpert(env)
    for _ in range(60):
        env.step(expert.act())
        if expert.phase == "travel":
            break
    assert expert.phase == "travel" and env.grasped == "red"
    fresh = ScriptedExpert(env)
    fresh.act()
    assert fresh.phase == "travel"
    while not env.step(fresh.act())[4]["is_success"]:
        assert env._steps < env._max_episode_steps
    assert fresh.phase in ("release", "retreat")


def test_recovery_demonstrations_start_from_a_perturbed_state():
    """perturb_steps: the recording starts after the expert's lead-in and the random actions, so the
    episode is the expert finishing from somewhere off its own path (and it does finish)."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.expert import record_expert

    env = RoboDreamerTabletopEnv(task="train", image_size=32)
    rng = np.random.default_rng(1)
    moved, solved = 0, 0
    for seed in range(40, 50):
        obs, _ = env.reset(seed=seed)
        episode = record_expert(env, obs, perturb_steps=8, rng=rng)
        moved += not np.allclose(episode.observations[0]["agent_pos"], obs["agent_pos"])
        solved += episode.success
        assert len(episode.observations) == len(episode.actions) + 1
    assert moved >= 9 and solved >= 9, (moved, solved)
    with pytest.raises(ValueError, match="needs an rng"):
        record_expert(env, obs, perturb_steps=3)
    with pytest.raises(ValueError, match="perturb_steps must be >= 0"):
        record_expert(env, obs, perturb_steps=-1, rng=rng)
    env.close()


def test_mid_episode_detours_carry_the_held_block_towards_a_wrong_one():
    """detour_latest: the detour comes after up to that many expert steps, so some recordings start with the named
    block held (carried along, fingers closed) away from the expert's path; the expert still finishes them. From the
    start (detour_latest=0) no recording starts with a block held."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.expert import record_expert

    env = RoboDreamerTabletopEnv(task="move red block near blue block", image_size=32)
    held_at_start = {}
    for latest in (0, 30):
        held, solved = 0, 0
        for seed in range(8):
            obs, _ = env.reset(seed=seed)
            steps = []  # (grasped, tcp) after every env step, the lead-in's included
            step = env.step
            env.step = lambda a, step=step: (r := step(a), steps.append((env.grasped, env.tcp.copy())))[0]
            episode = record_expert(env, obs, detour_steps=6, rng=np.random.default_rng(seed), detour_latest=latest)
            del env.step
            start = len(steps) - len(episode.actions) - 1  # the step whose observation the recording starts with
            held += start >= 0 and steps[start][0] == "red"
            solved += episode.success
        held_at_start[latest] = held
        assert solved >= 7, (latest, solved)
    assert held_at_start[0] == 0 and held_at_start[30] >= 2, held_at_start
    with pytest.raises(ValueError, match="detour_latest must be >= 0"):
        record_expert(env, obs, detour_steps=3, rng=np.random.default_rng(0), detour_latest=-1)
    env.close()


def test_hover_demonstrations_start_with_the_block_held_still_over_its_goal_and_end_placed():
    """hover_steps: the recording starts after the gripper held the carried block still over its goal, so its first
    state holds the block (lifted, over the goal) and the expert lowers, releases and succeeds from there."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.expert import record_expert

    env = RoboDreamerTabletopEnv(task="put red block on blue block", image_size=32)
    solved = 0
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        plain = len(record_expert(env, obs).actions)
        obs, _ = env.reset(seed=seed)
        episode = record_expert(env, obs, hover_steps=6, rng=np.random.default_rng(seed))
        assert env.grasped is None and len(episode.actions) < plain / 2  # the carry is not in it
        assert episode.actions[0][3] > 0 and min(a[3] for a in episode.actions) < 0  # it starts closed, then opens
        solved += episode.success
    assert solved >= 5, solved
    with pytest.raises(ValueError, match="carry to a place"):
        env.reset(seed=0, options={"instruction": "push red block near blue block"})
        record_expert(env, env._obs(), hover_steps=3, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="goes alone"):
        record_expert(env, obs, hover_steps=3, detour_steps=2, rng=np.random.default_rng(0))
    env.close()
