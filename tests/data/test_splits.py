"""Training / validation splits and the training subset of the data-scaling study."""
import pytest

from uniclothdiff.data.datasets import split_train_val


def test_the_validation_split_is_the_last_share_of_the_sorted_indices():
    train, val = split_train_val([5, 1, 3, 9, 7, 2, 8, 0, 4, 6], 0.2)
    assert val == {8, 9} and train == set(range(8))
    assert split_train_val([4], 0.5) == ({4}, set())  # a single item trains


@pytest.mark.parametrize("n", [10, 37, 120])
def test_a_training_subset_is_a_nested_prefix_and_leaves_validation_alone(n):
    idx = list(range(n))
    full_train, full_val = split_train_val(idx, 0.1)
    previous = set()
    for share in (0.05, 0.125, 0.25, 0.5, 1.0):
        train, val = split_train_val(idx, 0.1, share)
        assert val == full_val and train <= full_train and previous <= train
        assert len(train) == max(1, -(-int(share * 1e6) * len(full_train) // int(1e6)))  # ceil, at least one
        assert train == set(sorted(full_train)[:len(train)])
        previous = train
    assert previous == full_train
