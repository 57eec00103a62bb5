"""videosprites: video sprites after Schödl & Essa, "Machine Learning for
Video-Based Rendering" (NIPS 2000)."""

__version__ = "0.1.0"

from .errors import (ExtractionError, FormatError, InputError, ParameterError, StaleError,
                     VideoSpritesError)
from .library import SpriteLibrary
from .extraction.extract import extract
from .similarity.features import compute_features, load_features, pair_features, pair_features_block
from .similarity.l2 import l2_distance
from .similarity.active import propose_pairs
from .similarity.labels import LabelStore, Labels, rough_estimate, truth_labels
from .similarity.metric import TransitionClassifier, distance, transition_graph
from .project.learn import features_stage, label_folder, train
from .project.render import render_project
from .project.script import script_path
from .synth import load_pose, synthesize, true_alpha
from .motion.control import ControlTables, Controller, build_tables
from .render.player_bundle import export_player
from .motion.path import figure_eight, make_path
from .motion.path_files import load_path
from .motion.beam import beam_search
from .motion.quality import body_length, jump_visibility, path_measures
from .similarity.prune import candidate_transitions, descriptors
from .similarity.candidates import compute_candidates, load_candidates

__all__ = [
    "compute_features",
    "l2_distance",
    "load_features",
    "pair_features",
    "pair_features_block",
    "__version__",
    "LabelStore",
    "Labels",
    "TransitionClassifier",
    "distance",
    "propose_pairs",
    "rough_estimate",
    "label_folder",
    "render_project",
    "train",
    "transition_graph",
    "truth_labels",
    "ExtractionError",
    "extract",
    "FormatError",
    "InputError",
    "ParameterError",
    "SpriteLibrary",
    "StaleError",
    "VideoSpritesError",
    "load_pose",
    "synthesize",
    "true_alpha",
    "ControlTables",
    "Controller",
    "build_tables",
    "export_player",
    "figure_eight",
    "load_path",
    "make_path",
    "beam_search",
    "script_path",
    "body_length",
    "jump_visibility",
    "path_measures",
    "candidate_transitions",
    "descriptors",
    "compute_candidates",
    "features_stage",
    "load_candidates",
]
