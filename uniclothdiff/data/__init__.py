"""Shard IO: how stage outputs are written and read (the public reading API lives here)."""
from .episodes import Episode, PerceptionState, read_episodes, read_perception_states
from .observations import Observation, read_observations
from .npz import read_manifest, read_npz, sha256_file, write_json, write_npz

__all__ = ["Episode", "Observation", "PerceptionState", "read_observations", "read_episodes", "read_perception_states", "read_manifest",
           "read_npz", "sha256_file", "write_json", "write_npz"]
