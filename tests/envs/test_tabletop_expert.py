"""The scripted expert solves a sample of every template, quickly."""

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
