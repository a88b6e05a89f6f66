"""The scenario of a run: its keys (:mod:`.parameters`), loaded and resolved once (:mod:`.load`),
the step limits (:mod:`.limits`) and the macro steps (:mod:`.schedule`)."""
from ..errors import ScenarioError  # noqa: F401
from .load import (CHOICES, NAME_LENGTH, TRACK_CHOICE, TRACK_MODEL_KEYS, TRACK_MODELS,  # noqa: F401
                   Scenario, from_dict, has_structural_joint, label, load, load_any, parse_override,
                   passage, require, shipped, to_dict, to_toml, track_fmu, track_length,
                   track_model_overrides, track_parameters)
from .parameters import DEFAULTS  # noqa: F401
