"""The soft alpha of thin, faint parts (a larva's tail, a spider's legs) by
closed-form matting (Levin, Lischinski & Weiss 2008, through pymatting) for
:func:`videosprites.extraction.matte.matte`.

Difference matting (α = d / C) is exact where the object is wide and the
contrast well above the noise. In a thin part C can only be guessed from the
part itself, and when its contrast is a few noise σ the matte breaks into dots.
Closed-form matting fits α as a locally linear function of the colour in 3×3
windows, which regularises it along the part. It costs ~30 ms on a 66×75 crop,
so it is solved only in the box around the thin pixels and only where needed:
at least :data:`MIN_THIN` thin pixels whose median difference is below
:data:`SNR` × the noise σ (the C-start fish's tail; never the mouse's, whose
tail stands ~30σ above the noise).
"""
from __future__ import annotations

import numba
import numpy as np

from .morph import _square, square_filter

MIN_THIN = 10   # thin pixels below which no solve is worth it
SNR = 4.0       # median thin-pixel difference over the noise σ below which the part is "faint"
SURE = 0.95     # difference-matting α at or above which a pixel is a known foreground


def thin_pixels(core: np.ndarray, seed: np.ndarray, feather: int) -> np.ndarray:
    """(h, w) bool: pixels of the object's mask ``core`` with no interior pixel
    (:func:`videosprites.extraction.alpha.soft_alpha`'s) within ``feather`` + 1 px: its thin parts."""
    return _thin_kernel(np.ascontiguousarray(core, dtype=bool), np.ascontiguousarray(seed, dtype=bool), int(feather))


@numba.njit(cache=True, nogil=True)
def _thin_kernel(core, seed, feather):  # pragma: no cover - numba
    interior = _square(seed & core, 1, False) | _square(core, 2, False)
    return core & ~_square(interior, feather + 1, True)


def needed(d: np.ndarray, thin: np.ndarray, noise: float) -> bool:
    """True when the thin part is large and faint enough to solve (module docstring)."""
    return noise > 0 and int(thin.sum()) >= MIN_THIN and float(np.median(d[thin])) < SNR * noise


def refine(image: np.ndarray, alpha: np.ndarray, core: np.ndarray, thin: np.ndarray) -> np.ndarray:
    """Closed-form α in the box around the thin pixels, difference-matting α elsewhere.

    Trimap: foreground where the difference α ≥ :data:`SURE`, background
    outside the mask dilated by one pixel, unknown between.

    Parameters
    ----------
    image : (h, w) or (h, w, 3) uint8 ndarray (already through the luma table).
    alpha : (h, w) float64 ndarray, difference-matting α.
    core : (h, w) bool ndarray, the object's mask.
    thin : (h, w) bool ndarray, :func:`thin_pixels`.

    Returns
    -------
    (h, w) float64 ndarray in [0, 1]: a new array.
    """
    from pymatting import estimate_alpha_cf

    ys, xs = np.flatnonzero(thin.any(axis=1)), np.flatnonzero(thin.any(axis=0))
    sl = (slice(max(ys[0] - 3, 0), ys[-1] + 4), slice(max(xs[0] - 3, 0), xs[-1] + 4))
    a, mask = alpha[sl], core[sl]
    trimap = np.where(square_filter(mask, 1, dilate=True), 0.5, 0.0)
    trimap[mask & (a >= SURE)] = 1.0
    out = alpha.copy()
    if not (trimap == 1.0).any():
        return out
    rgb = image[sl].astype(np.float64) / 255.0
    rgb = np.repeat(rgb[..., None], 3, axis=2) if rgb.ndim == 2 else rgb
    solved = np.clip(estimate_alpha_cf(rgb, trimap), 0.0, 1.0)
    unknown = trimap == 0.5
    out[sl][unknown] = solved[unknown]
    return out
