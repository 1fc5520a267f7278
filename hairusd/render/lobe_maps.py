"""The artist controls' colour maps (hairusd.lobes, HairLobesAPI's hairusd:lobe:<lobe>:colorMap) looked up at
each hair's root uv, as the hairtype's colour maps are (render.maps): the fibre shading's per-curve lobe
colours (``curve_lobe_colors``, for HairBatch.set_lobe_colors). Nothing is built for a prim whose
hairtypes author no lobe colour map: its rows' models carry their constant colours.
"""
from __future__ import annotations

import numpy as np

from hairusd import tokens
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


def curve_lobe_colors(hair, row: np.ndarray | None, tints: ArtistControls | None = None,
                      diagnostics=None) -> np.ndarray | None:
    """Every curve's lobe colours (C, 3, 3), R, TT, TRT RGB, where a hairtype of the prim maps one (else
    None): curve c takes its hairtype row ``row[c]`` (HairtypeTables.row; rows past the hairtypes and
    curves without one: white), its lobe colour maps at its root uv, times the bound material's tints
    (``tints``: HairMaterial.lobes), as lobes.core_controls gives the rows' models. A map's non-finite
    or negative texels are black."""
    types = list(hair.hair_types)
    mapped = [i for i, ht in enumerate(types)
              if ht is not None and ht.controls is not None and any(lb.color_map for lb in ht.controls.lobes.values())]
    if not mapped or row is None:
        return None
    uv_all = hair.root_uv
    if uv_all is None or uv_all.shape != (hair.curve_count, 2):
        maps.report_once(f"{hair.source}: {hair.path}: lobe colour maps need a root uv (primvars:st); "
                         "the constant lobe colours are used", diagnostics)
        return None
    out = np.ones((hair.curve_count, 3, 3), np.float32)
    for i, ht in enumerate(types):
        if ht is None or ht.controls is None:
            continue
        members = np.flatnonzero(row == i)
        if not len(members):
            continue
        colors = lobe_colors(ht.controls, uv_all[members] if i in mapped else None, diagnostics)
        for k, name in enumerate(tokens.LOBES):
            out[members, k] = colors[name]
    out = np.clip(np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0), 0.0, None)
    if tints is not None:
        out *= np.array([tints.lobes[name].color for name in tokens.LOBES], np.float32)[None]
    return np.ascontiguousarray(out, np.float32)
