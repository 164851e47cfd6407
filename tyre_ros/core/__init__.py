"""The ROS-free core: tyre models as pure functions of numpy arrays.

This package imports numpy and the standard library only (a test enforces it).
"""

from .brush import BrushProfile, BrushResult, brush_profile, evaluate_brush
from .conventions import Regime, Status, regime_text, status_text
from .errors import TyreModelError, TyreRosError
from .params import BRUSH_SCHEMA, BrushParams, ParamSpec

__all__ = [
    'BRUSH_SCHEMA', 'BrushParams', 'BrushProfile', 'BrushResult', 'ParamSpec', 'Regime',
    'Status', 'TyreModelError', 'TyreRosError', 'brush_profile', 'evaluate_brush',
    'regime_text', 'status_text',
]
from .magic_formula import MFResult as MFResult, evaluate_mf as evaluate_mf  # noqa: E402
from .tir import TirTyre as TirTyre, load_tir as load_tir, parse_tir as parse_tir  # noqa: E402
from .transient import (  # noqa: E402
    TransientResult as TransientResult,
    TransientState as TransientState,
    TransientStatus as TransientStatus,
    relaxation_lengths as relaxation_lengths,
    step_transient as step_transient,
)
