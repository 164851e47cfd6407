"""One interface over every tyre model, for the node, the replay tool and the CLI.

``TyreModel`` bundles a model kind with its validated parameters; ``evaluate`` takes the
inputs of MODEL.md section 1 and returns that model's result object, which always has
``fx, fy, mz, mx, my`` (ISO-W, N and N*m), ``status`` (``Status`` codes) and the methods
``columns()`` (every output) and ``patch_columns()`` (the contact-patch state).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final, Protocol

import numpy as np
import numpy.typing as npt

from .brush import evaluate_brush
from .errors import TyreModelError
from .params import BrushParams

#: The model kinds, as the ``model`` parameter and ``--model`` option spell them.
MODEL_KINDS: Final[tuple[str, ...]] = ('brush', 'magic_formula')


class ModelResult(Protocol):
    """What every model's result provides."""

    @property
    def fx(self) -> npt.NDArray[np.float64]: ...
    @property
    def fy(self) -> npt.NDArray[np.float64]: ...
    @property
    def mz(self) -> npt.NDArray[np.float64]: ...
    @property
    def mx(self) -> npt.NDArray[np.float64]: ...
    @property
    def my(self) -> npt.NDArray[np.float64]: ...
    @property
    def status(self) -> npt.NDArray[np.uint8]: ...
    def columns(self) -> Mapping[str, npt.NDArray[Any]]: ...
    def patch_columns(self) -> Mapping[str, npt.NDArray[Any]]: ...


@dataclass(frozen=True)
class TyreModel:
    """A model kind and its parameters; immutable, so it can be swapped atomically."""

    kind: str
    brush: BrushParams
    tyre: Any = None  #: the loaded .tir property file when ``kind == 'magic_formula'``

    def __post_init__(self) -> None:
        if self.kind not in MODEL_KINDS:
            raise TyreModelError(f'unknown model {self.kind!r}; choose one of '
                                 f'{", ".join(MODEL_KINDS)}', key='model')
        if self.kind == 'magic_formula' and self.tyre is None:
            raise TyreModelError('the magic_formula model needs a .tir property file',
                                 key='magic_formula.tir_file')

    def evaluate(self, *, vx: npt.ArrayLike, slip: npt.ArrayLike, alpha: npt.ArrayLike,
                 fz: npt.ArrayLike, camber: npt.ArrayLike = 0.0,
                 pressure: npt.ArrayLike | None = None, path: str = 'auto') -> ModelResult:
        """Evaluate on broadcastable inputs (camber and pressure: Magic Formula only).

        ``path`` is passed to ``evaluate_brush`` (``'scalar'`` reproduces, for any batch,
        what small live batches compute; see there).
        """
        if self.kind == 'brush':
            return evaluate_brush(self.brush, vx=vx, slip=slip, alpha=alpha, fz=fz, path=path)
        from .magic_formula import evaluate_mf
        result: ModelResult = evaluate_mf(self.tyre, vx=vx, slip=slip, alpha=alpha, fz=fz,
                                          camber=camber, pressure=pressure, path=path)
        return result
