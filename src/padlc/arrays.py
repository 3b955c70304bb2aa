"""Named numpy array types shared by the stages: the shape is in the name and on
each line below, the dtype in the type.  (numpy's typing cannot check shapes;
these names say them where a bare ``np.ndarray`` would not.)"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

#: ``(H, W) bool``: a mask over the grid's cells (free, blocked, fits a pose).
Mask: TypeAlias = npt.NDArray[np.bool_]
#: ``(H, W) float``: a number per grid cell (clearance, ground height).
CellValues: TypeAlias = npt.NDArray[np.floating]
#: ``(H, W) uint8``: what entering each cell costs the search (0: impassable).
CellCosts: TypeAlias = npt.NDArray[np.uint8]
#: ``(n, 2) int64``: grid cells ``(row, col)``, e.g. a path from start to goal.
Cells: TypeAlias = npt.NDArray[np.int64]
#: ``(k, 2) float64``: world points ``(x, z)`` on the ground plane, e.g. a polyline.
Points2: TypeAlias = npt.NDArray[np.float64]
#: ``(n, 3) float64``: world points ``(x, y, z)``, +Y up.
Points3: TypeAlias = npt.NDArray[np.float64]
#: ``(F, J, 3) float64``: joint positions per frame (or ``(F, 3)`` root translations).
Positions: TypeAlias = npt.NDArray[np.float64]
#: ``(..., 4) float64``: unit quaternions ``(w, x, y, z)``.
Quats: TypeAlias = npt.NDArray[np.float64]
#: ``(...,) float64``: any other float array (its shape in the docstring).
Floats: TypeAlias = npt.NDArray[np.float64]
#: ``(...,) int64``: any other integer array (its shape in the docstring).
Ints: TypeAlias = npt.NDArray[np.int64]
#: ``(...,) bool``: any other boolean array, e.g. ``(F, K)`` foot contacts.
Bools: TypeAlias = npt.NDArray[np.bool_]
#: ``(..., 3, 3) float64``: rotation matrices (columns: the rotated x, y, z axes).
Matrices: TypeAlias = npt.NDArray[np.float64]
#: ``(..., 3) float64``: RGB colours in [0, 1], e.g. an ``(H, W, 3)`` image of the grid.
Colours: TypeAlias = npt.NDArray[np.float64]
#: ``(H, W, 4) uint8``: an RGBA picture (a rendered frame).
Pixels: TypeAlias = npt.NDArray[np.uint8]
