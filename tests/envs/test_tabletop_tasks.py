"""Templates parse into the parser's components; every success check on hand-built true and false states."""

import numpy as np
import pytest

from lerobot_robodreamer.envs import tasks
from lerobot_robodreamer.envs.tasks import SceneState, all_instructions, check_success, parse_task
from lerobot_robodreamer.envs.world import BLOCK_HALF, BOWL_FLOOR, BOWL_RIM_Z
from lerobot_robodreamer.language import parse_instruction

REST = BLOCK_HALF  # centre height of a block resting on the table


def scene(x=(0.0, 0.0, REST), y=(0.15, 0.0, REST), *, grasped=None, speed=0.0, max_bottom=0.0, y_start=None):
    """A two-block scene: red = X, blue = Y, the bowl at (-0.1, 0.1)."""
    pos = {"red": np.array(x, float), "blue": np.array(y, float), "green": np.array([0.2, 0.2, REST])}
    start = {**pos, "blue": np.array(y_start if y_start is not None else y, float)}
    return SceneState(positions=pos, initial_positions=start, bowl_pos=np.array([-0.1, 0.1, 0.0]),
                      grasped=grasped, speeds={"red": speed}, max_bottom={"red": max_bottom})


def test_template_set():
    instructions = all_instructions()
    assert len(instructions) == 160
    assert len({i.text for i in instructions}) == len(instructions)
    assert {i.verb for i in instructions} == set(tasks.VERBS)


@pytest.mark.parametrize("ins", all_instructions(), ids=lambda i: i.text)
def test_every_instruction_parses_into_its_components(ins):
    assert parse_instruction(ins.text) == ins.components
    assert parse_task(ins.text) == ins


def test_examples_of_the_brief():
    assert parse_task("move red block near blue block").components == ["move red block", "near blue block"]
    assert parse_task("pick green block from bowl").components == ["pick green block", "from bowl"]
    assert parse_task("  Pick RED block ").components == ["pick red block"]


@pytest.mark.parametrize(
    "text", ["fly red block", "move red block near red block", "pick purple block", "move red block", ""]
)
def test_unknown_instruction_is_refused_by_name(text):
    with pytest.raises(ValueError, match="Unknown tabletop instruction") as err:
        parse_task(text)
    assert repr(text) in str(err.value)


def check(text, state):
    return check_success(parse_task(text), state)


def test_pick():
    assert check("pick red block", scene(x=(0, 0, REST + tasks.LIFT_MIN_HEIGHT + 0.01)))
    assert not check("pick red block", scene())
    assert not check("pick red block", scene(x=(0, 0, REST + tasks.LIFT_MIN_HEIGHT - 0.01)))


def test_pick_from_bowl():
    lifted = BOWL_RIM_Z + tasks.FROM_BOWL_CLEARANCE + BLOCK_HALF + 0.01
    assert check("pick red block from bowl", scene(x=(-0.1, 0.1, lifted)))
    assert not check("pick red block from bowl", scene(x=(-0.1, 0.1, BOWL_FLOOR + BLOCK_HALF)))


def test_near():
    text = "move red block near blue block"
    assert check(text, scene(x=(0.05, 0.0, REST)))
    assert not check(text, scene(x=(0.0, 0.0, REST), y=(tasks.NEAR_MAX_DIST + 0.01, 0, REST)))
    assert not check(text, scene(x=(0.05, 0, REST + 0.05)))  # held above the table
    assert not check(text, scene(x=(0.05, 0, REST), grasped="red"))  # not released
    assert not check(text, scene(x=(0.05, 0, REST), speed=0.5))  # still sliding
    # The reference may not be dragged along: Y started 10 cm away from where it is now.
    assert not check(text, scene(x=(0.05, 0, REST), y_start=(0.15, 0.10, REST)))


@pytest.mark.parametrize("relation, d", [("to the left of", (-1, 0)), ("to the right of", (1, 0)),
                                          ("in front of", (0, -1)), ("behind", (0, 1))])
def test_directions(relation, d):
    text = f"move red block {relation} blue block"
    d = np.array([*d, 0.0])
    y = np.array([0.0, 0.0, REST])
    assert check(text, scene(x=y + 0.12 * d, y=y))
    assert not check(text, scene(x=y - 0.12 * d, y=y))  # opposite side
    assert not check(text, scene(x=y + 0.05 * d, y=y))  # overlapping: closer than a block
    assert not check(text, scene(x=y + 0.20 * d, y=y))  # too far to be "beside"
    perp = np.array([-d[1], d[0], 0.0])
    assert not check(text, scene(x=y + 0.12 * (d + perp), y=y))  # 45 degrees off the direction


def test_on():
    for verb in ("put", "place"):
        text = f"{verb} red block on blue block"
        assert check(text, scene(x=(0.15, 0.01, 3 * REST), y=(0.15, 0, REST)))
        assert not check(text, scene(x=(0.20, 0.0, 3 * REST), y=(0.15, 0, REST)))  # 5 cm off-centre
        assert not check(text, scene(x=(0.15, 0.0, 3 * REST), y=(0.15, 0, REST), grasped="red"))
        assert not check(text, scene(x=(0.25, 0.0, REST), y=(0.15, 0, REST)))


def test_into_bowl():
    text = "place red block into bowl"
    assert check(text, scene(x=(-0.1, 0.1, BOWL_FLOOR + BLOCK_HALF)))
    assert check(text, scene(x=(-0.1 + 0.035, 0.1 - 0.035, BOWL_FLOOR + BLOCK_HALF)))
    assert not check(text, scene(x=(-0.1, 0.1, BOWL_RIM_Z + BLOCK_HALF)))  # resting on the rim
    assert not check(text, scene(x=(0.1, 0.1, REST)))  # beside the bowl
    assert not check(text, scene(x=(-0.1, 0.1, BOWL_FLOOR + BLOCK_HALF), speed=0.3))  # still falling


def test_push_must_stay_on_the_table():
    placed = scene(x=(-0.12, 0.0, REST), y=(0.0, 0.0, REST))
    assert check("push red block to the left of blue block", placed)
    placed.max_bottom["red"] = tasks.PUSH_MAX_LIFT + 0.01  # it was carried, not pushed
    assert not check("push red block to the left of blue block", placed)
    assert check("move red block to the left of blue block", placed)


@pytest.mark.parametrize("text, state, reason", [
    ("push red block near blue block", scene(x=(0.05, 0, REST)), None),  # a success has no failure
    ("push red block near blue block", scene(x=(0.05, 0, REST), max_bottom=0.03), "pushed block lifted"),
    ("move red block near blue block", scene(x=(0.05, 0, REST), grasped="red"), "still held"),
    ("move red block near blue block", scene(x=(0.05, 0, REST), speed=0.2), "still moving"),
    ("move red block near blue block", scene(x=(0.05, 0, REST), y_start=(0.25, 0, REST)), "reference block moved"),
    ("move red block near blue block", scene(x=(-0.1, 0, REST)), "too far"),
    ("move red block near blue block", scene(x=(0.05, 0, REST + 0.05)), "not on the table"),
    ("move red block to the left of blue block", scene(x=(0.1, 0, REST)), "too close"),
    ("move red block to the left of blue block", scene(x=(-0.1, 0, REST)), "too far"),
    ("move red block to the left of blue block", scene(x=(0.15, 0.12, REST)), "wrong side"),
    ("put red block on blue block", scene(x=(0.1, 0, REST)), "not on the reference block"),
    ("put red block into bowl", scene(), "not in the bowl"),
    ("pick red block", scene(), "not lifted high enough"),
])
def test_failure_reason_names_the_first_check_a_state_fails(text, state, reason):
    assert tasks.failure_reason(parse_task(text), state) == reason
