"""Hazard (safety) maps over the landing-site frame, for hazard-aware re-targeting (issue 14).

A hazard map is a raster of safety values over a rectangle of the site frame's ``x``-``y``
plane, as a hazard-detection system (a lidar slope/roughness map, a shadow map) would give it:

* **File.** A grayscale PNG (8 or 16 bit; RGB(A) is turned to gray by the mean of its colour
  channels, alpha is ignored; values scaled to ``[0, 1]``, white = 1) or a ``.npy`` file with
  a 2-D array of finite numbers or booleans (True = 1, safe; ``numpy.save``; no pickles).
* **Orientation.** Row 0 is the *north* edge (largest ``y``), column 0 the *west* edge
  (smallest ``x``): the array reads like the picture, as ``matplotlib.pyplot.imshow(a,
  extent=extent)`` draws it with its default ``origin="upper"``.
* **Extent.** ``extent_m = [x_min, x_max, y_min, y_max]`` [m] (config key
  ``retarget.hazard_extent_m``), the outer edges of the raster; every cell is
  ``(x_max - x_min) / columns`` by ``(y_max - y_min) / rows`` metres.
* **Safe.** A cell is safe when its value is ``>= threshold`` (``retarget.safe_threshold``,
  default 0.5: white is safe, black is a hazard). A point is judged by the cell that contains
  it; points outside the raster are *unsafe* (terrain nobody has looked at).
* **Offset.** ``offset_m = (dx, dy)`` shifts the whole raster (``retarget.hazard_offset_m``):
  the map registration error a Monte Carlo campaign can disperse.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from softlanding.core.errors import InputError

__all__ = ["HazardMap", "load_hazard_map"]


@dataclass(frozen=True, eq=False)
class HazardMap:
    """A boolean safety raster ``safe`` (rows, columns) over ``extent_m`` (module docstring),
    shifted by ``offset_m`` [m]."""

    safe: np.ndarray
    extent_m: tuple[float, float, float, float]
    offset_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        safe = np.asarray(self.safe, dtype=bool)
        if safe.ndim != 2 or 0 in safe.shape:
            raise ValueError(f"safe must be a non-empty 2-D array (got shape {safe.shape})")
        x0, x1, y0, y1 = (float(v) for v in self.extent_m)
        if not (np.isfinite([x0, x1, y0, y1]).all() and x0 < x1 and y0 < y1):
            raise ValueError("extent_m must be finite [x_min, x_max, y_min, y_max], min < max")
        object.__setattr__(self, "safe", safe)
        object.__setattr__(self, "extent_m", (x0, x1, y0, y1))
        object.__setattr__(self, "offset_m", tuple(float(v) for v in self.offset_m))

    def cells(self, x: Any, y: Any, offset_m: Any = None, xp: Any = np) -> tuple[Any, Any, Any]:
        """Row and column of the cell holding each point ``(x, y)`` [m], and whether it lies
        on the raster; ``offset_m`` overrides the map's offset (a traced value with
        ``xp=jax.numpy``)."""
        dx, dy = self.offset_m if offset_m is None else (offset_m[0], offset_m[1])
        x0, x1, y0, y1 = self.extent_m
        rows, cols = self.safe.shape
        u = (xp.asarray(x) - dx - x0) / (x1 - x0) * cols
        v = (y1 - (xp.asarray(y) - dy)) / (y1 - y0) * rows
        inside = (u >= 0) & (u < cols) & (v >= 0) & (v < rows)
        col = xp.clip(xp.floor(u), 0, cols - 1).astype(xp.int32)
        row = xp.clip(xp.floor(v), 0, rows - 1).astype(xp.int32)
        return row, col, inside

    def is_safe(self, x: Any, y: Any, offset_m: Any = None) -> np.ndarray:
        """Whether each point ``(x, y)`` [m] is on a safe cell (False off the raster)."""
        row, col, inside = self.cells(x, y, offset_m)
        return np.asarray(inside & self.safe[row, col], dtype=bool)

    def is_safe_jax(self, x: Any, y: Any, offset_m: Any) -> Any:
        """:meth:`is_safe` for traced points and a traced offset (inside ``jit``/``vmap``)."""
        row, col, inside = self.cells(x, y, offset_m, xp=jnp)
        return inside & jnp.asarray(self.safe)[row, col]

    @property
    def safe_fraction(self) -> float:
        """Fraction of the raster's cells that are safe."""
        return float(self.safe.mean())


def _gray(path: Path, field: str) -> np.ndarray:
    from matplotlib import image

    try:
        a = np.asarray(image.imread(path), dtype=float)
    except (OSError, ValueError, SyntaxError) as exc:
        raise InputError(field, f"{path}: not a readable PNG ({exc})") from None
    if a.ndim == 3:
        a = a[..., :3].mean(axis=2) if a.shape[2] >= 3 else a[..., 0]
    return a


def load_hazard_map(
    path: Path | str,
    extent_m: Any,
    threshold: float = 0.5,
    offset_m: Any = (0.0, 0.0),
    field: str = "retarget.hazard_map",
) -> HazardMap:
    """Read a hazard map (PNG or ``.npy``, module docstring); :class:`InputError` naming
    ``field`` when the file is missing, unreadable, not 2-D or not finite."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise InputError(field, f"{p}: no such file", got=str(path))
    suffix = p.suffix.lower()
    if suffix == ".png":
        values = _gray(p, field)
    elif suffix == ".npy":
        try:
            values = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(field, f"{p}: not a readable .npy array ({exc})") from None
    else:
        raise InputError(field, "must be a .png or .npy file", got=str(path))
    values = np.asarray(values)
    if values.dtype == bool:  # a safety mask: True = safe
        values = values.astype(float)
    if values.ndim != 2 or 0 in values.shape:
        raise InputError(field, f"{p}: must hold a 2-D raster (got shape {values.shape})")
    if not np.issubdtype(values.dtype, np.number) or not np.all(np.isfinite(values)):
        raise InputError(field, f"{p}: values must be finite numbers")
    try:
        return HazardMap(values >= threshold, tuple(extent_m), tuple(offset_m))
    except ValueError as exc:
        raise InputError("retarget.hazard_extent_m", str(exc), got=list(extent_m)) from None
