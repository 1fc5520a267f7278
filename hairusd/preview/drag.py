"""The preview's view while the light is dragged: fewer segments drawn and fewer points shaded.

A software rasteriser cannot draw 100k hairs ten times a second, nor can two cores shade their points as
often. While a light slider is held, the window (preview/viewer.py) hides its hair and shows this view
instead: the hairs gathered again under the window's drag budget (``DRAG_SEGMENT_BUDGET`` by default,
preview/data.py's every-k-th-hair decimation), shaded by the same core batches (``PointShading
.for_buffers``) with the key at ``DRAG_SHADE_STRIDE`` along each hair. On release the full view is shaded
and shown again. Built the first time a drag needs it.
"""
from __future__ import annotations

import numpy as np

from hairusd.preview.colors import attenuation, linear_to_srgb8
from hairusd.preview.data import HairBuffers, gather_hair
from hairusd.preview.shading import DRAG_SHADE_STRIDE, PointShading


def needs_drag_view(hair: HairBuffers, budget: int) -> bool:
    """Whether the drawn hair has more segments than a drag frame draws."""
    return hair.segments_shown > budget


class DragView:
    """The thinner hair shown while the light is dragged: its buffers, dataset, actor and shading."""

    def __init__(self, plotter, hair_prims, shading: PointShading | None, cells, budget: int):
        """cells(offsets, connectivity): the window's VTK polyline cell array builder."""
        import pyvista as pv

        self.hair: HairBuffers = gather_hair(hair_prims, budget)
        h = self.hair
        self.shading = shading.for_buffers(h) if shading is not None else None
        self.poly = pv.PolyData()
        self.poly.points = h.points
        self.poly.SetLines(cells(h.offsets, np.arange(len(h.points), dtype=np.int64)))
        self.poly.point_data["rgb"] = h.plain.copy()
        self.rgb = self.poly.point_data["rgb"]  # a numpy view of VTK's array: recolour in place
        self.actor = plotter.add_mesh(self.poly, scalars="rgb", rgb=True, lighting=False, line_width=1,
                                      show_scalar_bar=False, name="hair while dragging", reset_camera=False)
        self.actor.SetVisibility(False)
        self._baked = ~np.isnan(h.depth)

    def recolour(self, mode: str, w2c: np.ndarray, ortho: bool, light: np.ndarray, centre) -> None:
        """The drag view's colours for a mode ("shaded" or "shadow"), the key at the drag stride."""
        h = self.hair
        if mode == "shaded" and self.shading is not None:
            self.shading.add_key = True
            self.shading.shade(w2c, ortho, light, centre, srgb8=self.rgb, stride=DRAG_SHADE_STRIDE)
        elif mode == "shadow" and h.any_baked:
            grey = linear_to_srgb8(attenuation(h.normals, h.depth, h.optical, light.astype(np.float32)))
            self.rgb[:] = np.where(self._baked[:, None], grey[:, None], h.plain)
        else:
            self.rgb[:] = h.plain
        self.poly.GetPointData().GetArray("rgb").Modified()

    def show(self, shown: bool) -> None:
        self.actor.SetVisibility(bool(shown))
