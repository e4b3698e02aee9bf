"""The exact paired sign-flip test behind bench/humanoid_standup.py's p-values."""

import pytest

from bench.humanoid_standup import MAX_EXACT_EPISODES, paired_sign_flip_p


def test_every_pair_higher_gives_the_smallest_p_the_test_can_give() -> None:
    assert paired_sign_flip_p([5.0, 7.0, 9.0, 4.0], [1.0, 2.0, 3.0, 1.0]) == 1 / 2 ** 4


def test_no_difference_or_every_pair_lower_gives_p_one() -> None:
    assert paired_sign_flip_p([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == 1.0
    assert paired_sign_flip_p([0.0, 0.0, 0.0], [1.0, 2.0, 3.0]) == 1.0


def test_mixed_pairs_count_the_assignments_at_least_as_extreme() -> None:
    # |d| = (3, 1): sign assignments give means 2, 1, -1, -2; the observed (3, -1) gives 1
    assert paired_sign_flip_p([4.0, 0.0], [1.0, 1.0]) == 0.5


def test_large_returns_still_count_the_observed_assignment() -> None:
    trained = [84_609.123 + 1_000.7 * i for i in range(16)]
    random = [33_153.456 + 13.1 * i for i in range(16)]
    assert paired_sign_flip_p(trained, random) == 1 / 2 ** 16


@pytest.mark.parametrize("n", [0, MAX_EXACT_EPISODES + 1])
def test_episode_counts_outside_the_exact_range_are_refused(n: int) -> None:
    with pytest.raises(ValueError, match=f"got {n}"):
        paired_sign_flip_p([1.0] * n, [0.0] * n)
