"""The stall re-plan's pieces: the demonstrations' least motion with the gripper closed, and the loop's detector."""

import numpy as np
import pytest
import torch

from lerobot_robodreamer.stall import (
    StallDetector,
    carry_distances,
    demonstration_release_distance,
    demonstration_stall_distance,
    stall_windows,
)


def test_stall_windows_count_only_windows_whose_actions_all_closed_the_gripper():
    states = np.arange(6, dtype=float)[:, None] * [1.0, 0.0]  # moves 1 per step along x
    closed = np.array([True, True, False, True, True, True])
    # windows of 2 steps end at t = 2..5; their actions t-2, t-1 must be closed: t = 2 (0, 1) and t = 5 (3, 4)
    np.testing.assert_allclose(stall_windows(states, closed, 2), [2.0, 2.0])
    assert len(stall_windows(states, closed, 6)) == 0  # shorter than the window
    with pytest.raises(ValueError, match=r"\(N, S\)"):
        stall_windows(states[:, 0], closed, 2)


def test_demonstration_stall_distance_is_the_least_motion_of_any_closed_window():
    slow = (np.arange(5, dtype=float)[:, None] * 0.1, np.ones(5, dtype=bool))
    fast = (np.arange(5, dtype=float)[:, None], np.ones(5, dtype=bool))
    assert demonstration_stall_distance([fast, slow], 2) == pytest.approx(0.2)
    with pytest.raises(ValueError, match="No demonstration holds the gripper closed"):
        demonstration_stall_distance([(fast[0], np.zeros(5, dtype=bool))], 2)


def test_stall_detector_fires_for_a_still_closed_row_then_waits_a_window():
    detector = StallDetector(steps=3, distance=0.5, closed_above=0.0)
    closed, opened = torch.tensor([[0.0, 1.0], [0.0, 1.0]]), torch.tensor([[0.0, -1.0], [0.0, -1.0]])
    still = torch.tensor([[0.0], [0.0]])
    fired = []
    for t in range(8):  # row 0 stays still, row 1 moves 1 per step
        fired.append(detector.observe(torch.tensor([[0.0], [float(t)]])))
        detector.acted(closed)
    assert fired == [False, False, False, True, False, False, True, False]  # any row, then a full window again
    detector.reset()
    for t in range(6):  # open gripper: never a stall
        assert not detector.observe(still)
        detector.acted(opened)
    with pytest.raises(ValueError, match="distance > 0"):
        StallDetector(steps=3, distance=0.0, closed_above=0.0)


def test_carry_distances_measure_each_closed_run_that_ends_in_a_release():
    states = np.array([[0, 0, 0, 9], [0, 0, 0, 9], [3, 4, 0, 0], [3, 4, 0, 0], [3, 4, 0, 5], [1, 0, 0, 5], [2, 0, 0, 5]], float)
    closed = np.array([False, True, True, True, False, True, True])  # closes at 1, opens at 4; closes at 5, never opens
    np.testing.assert_allclose(carry_distances(states, closed), [5.0])  # the finger dimension (3) plays no part
    np.testing.assert_allclose(carry_distances(states[1:], closed[1:]), [5.0])  # closed from the first step
    assert len(carry_distances(states, np.zeros(7, dtype=bool))) == 0
    episodes = [(states, closed), (states * 2, closed)]
    assert demonstration_release_distance(episodes, quantile=0.0) == pytest.approx(5.0)
    assert demonstration_release_distance(episodes, quantile=1.0) == pytest.approx(10.0)
    with pytest.raises(ValueError, match="no carry"):
        demonstration_release_distance([(states, np.zeros(7, dtype=bool))])


def test_carried_tells_a_stall_after_a_carry_from_a_grasp_still_closing():
    detector = StallDetector(steps=2, distance=0.5, closed_above=0.0)
    closed = torch.tensor([[0.0, 1.0], [0.0, 1.0]])
    path = [0.0, 2.0, 4.0, 4.0, 4.0]  # row 0 carries 4 and holds still; row 1 never moves
    verdicts = []
    for x0 in path:
        if detector.observe(torch.tensor([[x0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])):
            verdicts.append((detector.stalled_rows.tolist(), detector.carried(3.0).tolist()))
        detector.acted(closed)
    # row 1 stalls first (a grasp closing, say), then both: only row 0 has carried
    assert verdicts == [([False, True], [True, False]), ([True, True], [True, False])]
    detector.observe(torch.tensor([[4.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]))
    detector.acted(torch.tensor([[0.0, -1.0], [0.0, 1.0]]))  # row 0 opens
    assert detector.carried(0.0).tolist() == [False, True]  # an open gripper carries nothing
