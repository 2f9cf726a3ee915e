"""Clean shade shapes (beyond the paper): the lit / shade classes of eq. 26 are
thresholds of I_diffuse, so where skeletons merge, the gradient's small ripples
cut the shade into specks of a few pixels that a cel animator would never
paint. After the marcher, every connected region of one class (per material,
pixel-centre classes) smaller than ``MIN_REGION`` pixels that lies wholly inside
its material's surface (``EDGE_MARGIN`` pixels clear of any other material, of
empty pixels and of outline edges) takes the class around it: its pixels are
recoloured with the other diffuse colour (the highlight of eq. 25 kept). The
``I_diffuse`` AOV keeps the unmodified intensities.

:func:`count_blotches` counts such regions (what a test and the benchmark
measure before and after).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

MIN_REGION = 16  # pixels
EDGE_MARGIN = 2  # pixels


def _small_interior_regions(cls: np.ndarray, interior: np.ndarray, size: int) -> np.ndarray:
    """Pixels of ``cls``'s connected regions smaller than ``size`` that lie in ``interior``."""
    labels, count = ndimage.label(cls)
    if count == 0:
        return np.zeros_like(cls)
    index = np.arange(1, count + 1)
    sizes = ndimage.sum(cls, labels, index)
    inside = ndimage.minimum(interior, labels, index).astype(bool)
    keep = np.zeros(count + 1, dtype=bool)
    keep[1:] = (sizes < size) & inside
    return keep[labels]


def _interior(material: np.ndarray, m: int, edges: np.ndarray | None) -> np.ndarray:
    """Pixels of material ``m`` at least EDGE_MARGIN from anything else (and from edges)."""
    other = material != m
    if edges is not None:
        other = other | edges
    return ~ndimage.binary_dilation(other, iterations=EDGE_MARGIN)


def lit_classes(intensity: np.ndarray, material: np.ndarray, t_diffuse) -> np.ndarray:
    """(H, W) bool: pixel-centre class of eq. 26, True = lit (I_diffuse > t_diffuse);
    ``t_diffuse`` per material."""
    t = np.asarray(t_diffuse, dtype=np.float32)
    return (material >= 0) & (intensity[..., 1] > t[np.clip(material, 0, len(t) - 1)])


def count_blotches(lit: np.ndarray, material: np.ndarray, edges: np.ndarray | None = None) -> int:
    """Shade regions (``~lit``) smaller than MIN_REGION pixels away from silhouettes,
    other materials and ``edges`` (e.g. outline pixels), over all materials."""
    total = 0
    for m in np.unique(material[material >= 0]):
        mine = material == m
        small = _small_interior_regions(mine & ~lit, _interior(material, m, edges), MIN_REGION)
        total += int(ndimage.label(small)[1])
    return total


def clean_shade_regions(
    beauty: np.ndarray, intensity: np.ndarray, material: np.ndarray, materials, threads: int = 0
) -> np.ndarray:
    """Recolour small interior lit/shade specks in place (premultiplied ``beauty``; in
    C++, the GIL released); ``materials`` are the marcher's ToonMaterial values
    (t_specular, t_diffuse, c_specular, c_diffuse, c_shade; scene linear). Returns
    the lit classes after."""
    from celhair._core import render as core

    lit = core.clean_shade(
        beauty,
        intensity,
        material,
        list(materials),
        min_region=MIN_REGION,
        edge_margin=EDGE_MARGIN,
        threads=threads,
    )
    return lit.view(np.bool_)
