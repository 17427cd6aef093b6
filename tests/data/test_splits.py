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


def test_mid_manipulation_frames_split_by_episode_as_the_dynamics_models_split_it(monkeypatch):
    """perception_splits: a training episode's mid-manipulation frames train the perception models unless the
    episode is one the dynamics models validate on (then they validate the DPM). The split is over every
    training episode (the fuse manifest's list), so an episode whose frames were all dropped does not move
    the boundary. Perception states split by their own index; the test split stays the held-out states."""
    from types import SimpleNamespace

    import numpy as np

    from uniclothdiff.data import datasets

    def obs(source, index, frame, split):
        pos = np.full((4, 3), index + max(frame, 0) / 100, np.float32)
        return SimpleNamespace(source=source, index=index, frame=frame, split=split, points=pos.copy(),
                               positions=pos)

    states = [obs("perception", i, -1, "train") for i in range(10)] + [obs("perception", 10, -1, "test")]
    episodes = list(range(11))
    # Episode 0's frames were all given up by fuse: 10 episodes have frames, 11 are training episodes.
    moving = [obs("manipulation", e, f, "train") for e in episodes[1:] for f in (5, 9)]
    firsts = [obs("episode", e, f, "train") for e in episodes for f in (0, 1, 2)]
    monkeypatch.setattr(datasets, "read_observations", lambda _: states + firsts + moving)
    monkeypatch.setattr(datasets, "read_manifest", lambda *a, **k: {"train_episodes": episodes})
    train, val, test = datasets.perception_splits("fuse", 0.1, datasets.PerceptionAugment.none())
    # The dynamics models validate on the last ceil(0.1 * 11) = 2 training episodes: 9 and 10.
    assert split_train_val(episodes, 0.1)[1] == {9, 10}
    frames = lambda pairs: sorted(np.round(pairs.positions[:, 0, 0], 2).tolist())  # noqa: E731
    assert frames(val) == pytest.approx([9.0, 9.05, 9.09, 10.05, 10.09])  # state 9, episodes 9 and 10
    assert len(train) == 9 + 2 * 8 and len(test) == 1  # states 0-8, episodes 1-8
    assert not {int(x) for x in frames(train) if x % 1 > 0.01} & {9, 10}
    # The training share keeps a prefix of the training episodes, and the same validation episodes.
    train, val, _ = datasets.perception_splits("fuse", 0.1, datasets.PerceptionAugment.none(), train_subset=0.5)
    assert frames(val) == pytest.approx([9.0, 9.05, 9.09, 10.05, 10.09])
    assert len(train) == 5 + 2 * 4  # states 0-4, episodes 1-4 of the prefix 0-4
    monkeypatch.setattr(datasets, "read_manifest", lambda *a, **k: {})
    with pytest.raises(ValueError, match="lists no train_episodes"):
        datasets.perception_splits("fuse", 0.1, datasets.PerceptionAugment.none())
