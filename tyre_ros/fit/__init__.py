"""Identification of brush parameters from a Magic Formula ``.tir`` file or measured data
(``tyre-ros fit``), and the characteristic curves and carpet plots (``tyre-ros plot``).

Outside the core: this package uses scipy (``optimize.least_squares``); the core stays
numpy-only. See docs/identification.md.
"""

from .brush_fit import DEFAULT_FREE, ErrorRow, FitResult, fit_brush, predict
from .data import Samples, read_samples_csv, samples_from_tir

__all__ = ['DEFAULT_FREE', 'ErrorRow', 'FitResult', 'Samples', 'fit_brush', 'predict',
           'read_samples_csv', 'samples_from_tir']
