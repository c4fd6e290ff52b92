"""``hdrvo augment``: training sets (pairs, triplets, recurrent pairs) from illumination sets."""

from .builder import build_training_set
from .conditions import CONDITIONS, apply_condition
from .layouts import SceneSource, find_scenes

__all__ = ["CONDITIONS", "SceneSource", "apply_condition", "build_training_set", "find_scenes"]
