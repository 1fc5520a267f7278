"""The artist controls' colour maps (hairusd.lobes, HairLobesAPI's hairusd:lobe:<lobe>:colorMap) looked up at
each hair's root uv, as the hairtype's colour maps are (render.maps): for the fibre shading's per-lobe
colours, per curve.
"""
from __future__ import annotations

import numpy as np

from hairusd.lobes import ArtistControls
from hairusd.render import maps


def lobe_colors(controls: ArtistControls, root_uv: np.ndarray | None, diagnostics=None) -> dict:
    """Each lobe's colour per curve: (1, 3) where constant, (C, 3) where its map is looked up at the
    hairs' root uv (root_uv (C, 2): the hairs of one hairtype; the MIP level from their uv range)."""
    out = {}
    for name, lobe in controls.lobes.items():
        constant = np.asarray(lobe.color, np.float32).reshape(1, 3)
        tex = maps.load_texture(lobe.color_map, diagnostics) if lobe.color_map and root_uv is not None else None
        if tex is None:
            out[name] = constant
            continue
        out[name] = maps.color_lookup(tex, root_uv, maps.mip_level(tex, root_uv), constant[0]).astype(np.float32)
    return out
