"""Synthetic creatures with exact ground truth (``vsprite synth``): :mod:`.clip`
writes the video and its pose CSV; :mod:`.fish` and :mod:`.legged` are the two
builds, :mod:`.scene` the harder scenes (a second creature, a thin tail, lighting
drift), :mod:`.body` what they share."""
from .clip import COLUMNS, CREATURES, background, load_pose, pose_path, synthesize, true_alpha

__all__ = ["COLUMNS", "CREATURES", "background", "load_pose", "pose_path", "synthesize", "true_alpha"]
