"""The render-time scene filters: clipping, hair culling, level of detail (docs/design.md §2; seed: "Hair
Geometry", "Hair Culling").

Each is a single-input filter that wraps the scene index and rewrites one aspect of its hair prims, the
per-curve ``curve_weight`` (opacity weight, 0 = the hair is dropped before any tessellation) and
``curve_width_scale``; everything else passes through. The per-hair work is the C++ core's
(``src/filters``), one call per prim over all its curves.

- ``ClipFilter``: whole hairs whose cubic hull, widened by their widths, lies outside the view frustum
  grown by a margin in pixels get weight 0 (``hairs_clipped``).
- ``CullFilter``: the baked self-shadow normal of each hair (mean over its control points) against the
  direction to the eye; full weight up to the hairtype's ``cullFadeAngle``, linear fade to 0 at its
  ``cullAngle``, culled past it (``hairs_culled``). Angles per hairtype or ``--cull-angles LO HI``.
  Prims without a bake are left as they are (the render command prints one notice).
- ``LodFilter``: hair count follows projected density: each hair keeps with probability ``f`` =
  clamp(max(D_target / D, w_px / max_width_px), f_min, 1), where D is the number of hairs sharing its
  pixels (a coarse screen grid) and w_px its projected width; a stable per-hair rank (hash of the curve
  index) decides which go first, hairs fade out over a band of rank rather than popping, and the widths
  of those left are scaled by 1/f, so that the covered area is kept (``hairs_lod_dropped``).

``render_filters(view, settings, options)`` gives the chain as ``f(index, diagnostics) -> index``
callables (the shape ``scene.pipeline.build_scene`` takes); ``apply_filters`` wraps an index that is
already built (the view needs the stage's cameras first).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from hairusd import _core
from hairusd.defaults import HAIR_TYPE, SELF_SHADOW_SCALE
from hairusd.errors import Diagnostics
from hairusd.prims import HairPrim
from hairusd.scene.validate import transform_width_scale


@dataclass
class FilterSettings:
    """Which filters run and how (the render command's flags)."""

    clip: bool = True
    clip_margin_px: float = 2.0
    # culling by the baked normal is opt-in: the core's exact occlusion test already drops the hair the
    # meshes hide, so what culling adds is hair that may show (through gaps, below a head)
    cull: bool = False
    cull_angles: tuple[float, float] | None = None  # overrides every hairtype's (fade, cull)
    cull_mean_normal: bool = True  # False: the root's normal
    # culling applies only as far as a hair is hidden: fully where V, its sphere-model visibility towards
    # the eye, is at most half this, not at all from this on (src/filters/filters.hpp); a culled hair loses
    # at most half this of its coverage under the sphere model; None: the angles alone (the seed's culling)
    cull_max_visibility: float | None = 0.02
    lod: bool = True
    lod_hairs_per_pixel: float = 16.0  # hairs kept through a pixel where they are denser than this
    lod_max_width_px: float = 1.0  # never boost a hair past this screen width
    lod_band: float = 0.5  # fade band, relative to the rank threshold
    lod_min_fraction: float = 0.02
    lod_cell_px: int = 4
    lod_seed: int = 0

    @classmethod
    def off(cls) -> "FilterSettings":
        return cls(clip=False, cull=False, lod=False)


def _copy(hair: HairPrim, **changes) -> HairPrim:
    return dataclasses.replace(hair, **changes)


def _hairtype_rows(hair: HairPrim) -> np.ndarray | None:
    """Per-curve index into hair.hair_types, -1 where none (None when the prim has no hairtypes)."""
    if hair.hairtype is None or not any(hair.hair_types):
        return None
    return hair.hairtype


def hairtype_values_per_curve(hair: HairPrim, attr: str) -> np.ndarray | None:
    """Each curve's hairtype attribute ``attr``; HairType's schema fallback where a curve has none."""
    fallback = getattr(HAIR_TYPE, attr)
    rows = _hairtype_rows(hair)
    if rows is None:
        return None
    table = np.array([getattr(ht, attr) if ht is not None else fallback for ht in hair.hair_types] + [fallback],
                     np.float32)
    return table[np.where(rows >= 0, rows, len(hair.hair_types))]


def width_multiplier(hair: HairPrim) -> np.ndarray | None:
    """Per-curve width multiplier the tessellator will apply: hairtype widthScale x curve_width_scale."""
    ws = hairtype_values_per_curve(hair, "width_scale")
    if hair.curve_width_scale is not None:
        ws = hair.curve_width_scale if ws is None else ws * hair.curve_width_scale
    return None if ws is None else np.ascontiguousarray(ws, np.float32)


def _widths(hair: HairPrim):
    """The widths as the tessellator draws them: scaled by the prim's transform (as the delegate does)."""
    if hair.widths is None:
        return None, 0
    widths = np.ascontiguousarray(hair.widths.values.reshape(-1), np.float32)
    scale = transform_width_scale(hair)
    return (widths if scale == 1 else widths * scale), hair.widths.interp_code


class _HairFilter:
    """Shared shape: lazily rewrites each hair prim once; everything else passes through."""

    name = "filter"

    def __init__(self, source, diagnostics: Diagnostics, view):
        self._source = source
        self.diagnostics = diagnostics
        self.view = view
        self._hair: list[HairPrim] | None = None
        self.counts = {"dropped": 0, "faded": 0, "judged": 0}
        self.seconds = 0.0

    def __getattr__(self, name):  # everything but hair passes through unchanged
        return getattr(self._source, name)

    def hair_prims(self) -> list[HairPrim]:
        if self._hair is None:
            source = self._source.hair_prims()
            t0 = time.perf_counter()
            self._hair = [self.filter_hair(h) for h in source]
            self.seconds = time.perf_counter() - t0
        return self._hair

    def filter_hair(self, hair: HairPrim) -> HairPrim:
        raise NotImplementedError

    def _camera(self, hair: HairPrim, widths: bool = False):
        """(the prim's curves as a core HairBatch, with their widths when asked; the core's view)."""
        t, b, w = hair.codes
        to_camera = np.ascontiguousarray(hair.to_world @ self.view.world_to_camera, np.float64)
        batch = _core.HairBatch(np.ascontiguousarray(hair.points, np.float32),
                                np.ascontiguousarray(hair.counts, np.int32), t, b, w, to_camera)
        if widths:
            batch.set_widths(*_widths(hair))
        return batch, self.view.core_params()

    def _count(self, st: _core.FilterStats) -> None:
        for k in self.counts:
            self.counts[k] += int(getattr(st, k))

    def own_stats(self) -> dict:
        return {}

    def filter_stats(self) -> dict:
        """Counts of this filter and those below it; ``time_s`` per filter."""
        below = getattr(self._source, "filter_stats", None)
        stats = below() if callable(below) else {"time_s": {}}
        self.hair_prims()
        stats.update(self.own_stats())
        stats["time_s"] = dict(stats.get("time_s", {}), **{self.name: self.seconds})
        return stats


class ClipFilter(_HairFilter):
    """Frustum clipping of whole hairs before tessellation."""

    name = "clip"

    def __init__(self, source, diagnostics, view, margin_px: float = 2.0):
        super().__init__(source, diagnostics, view)
        self.margin_px = margin_px

    def filter_hair(self, hair: HairPrim) -> HairPrim:
        if hair.curve_count == 0:
            return hair
        weight, st = _core.clip_curves(*self._camera(hair, widths=True), margin_px=self.margin_px,
                                       width_scale=width_multiplier(hair), weight=hair.curve_weight)
        self._count(st)
        return _copy(hair, curve_weight=weight)

    def own_stats(self) -> dict:
        return {"hairs_clipped": self.counts["dropped"]}


class CullFilter(_HairFilter):
    """Hair culling by the baked self-shadow normal, with a fade between two angles."""

    name = "cull"

    def __init__(self, source, diagnostics, view, angles: tuple[float, float] | None = None,
                 mean_normal: bool = True, max_visibility: float | None = FilterSettings.cull_max_visibility):
        super().__init__(source, diagnostics, view)
        self.angles = angles
        self.mean_normal = mean_normal
        self.max_visibility = max_visibility
        self.unbaked: list[str] = []
        self.baked = 0
        self.no_normal = 0
        self.no_occluder: list[str] = []
        # culling drops hair facing away from the eye on the assumption that the body it grows from
        # hides it: with no mesh in the stage nothing does (a groom without skin, a lawn seen from
        # above shows its hair facing down), so nothing is culled
        self.has_occluder = bool(source.meshes())

    def filter_hair(self, hair: HairPrim) -> HairPrim:
        if hair.curve_count == 0:
            return hair
        if not hair.baked:
            self.unbaked.append(hair.path)
            return hair
        if not self.has_occluder:
            if not self.no_occluder:
                self.diagnostics.note(f"{hair.path}: not culled: the stage has no mesh to hide the hair that "
                                      "faces away (culling assumes a body behind it)")
            self.no_occluder.append(hair.path)
            return hair
        self.baked += 1
        if self.angles is not None:
            fade, cull = None, None
            fade_c, cull_c = self.angles
        else:
            fade = hairtype_values_per_curve(hair, "cull_fade_angle")
            cull = hairtype_values_per_curve(hair, "cull_angle")
            fade_c, cull_c = HAIR_TYPE.cull_fade_angle, HAIR_TYPE.cull_angle
        normals = np.ascontiguousarray(hair.self_shadow_normal, np.float32).reshape(-1, 3)
        weight, st = _core.cull_curves(*self._camera(hair), normals, fade=fade_c, cull=cull_c,
                                       mean_normal=self.mean_normal, fade_deg=fade, cull_deg=cull,
                                       weight=hair.curve_weight, **self._visibility(hair))
        self._count(st)
        self.no_normal += int(st.no_data)
        return _copy(hair, curve_weight=weight)

    def _visibility(self, hair: HairPrim) -> dict:
        """cull_curves' visibility arguments: the bake's depth and the sphere model's optical depth scale
        per curve (self-shadow scale x the hairtypes' shadow density); none with max_visibility None."""
        if self.max_visibility is None:
            return {}
        scale = float(hair.self_shadow_scale or SELF_SHADOW_SCALE)
        density = hairtype_values_per_curve(hair, "shadow_density")
        optical = scale * HAIR_TYPE.shadow_density if density is None else np.ascontiguousarray(density * scale,
                                                                                                  np.float32)
        return {"depth": np.ascontiguousarray(hair.self_shadow_depth, np.float32).reshape(-1), "optical": optical,
                "max_visibility": self.max_visibility}

    def own_stats(self) -> dict:
        return {"hairs_culled": self.counts["dropped"], "hairs_cull_faded": self.counts["faded"],
                "cull_unbaked_prims": list(self.unbaked), "cull_baked_prims": self.baked,
                "cull_no_occluder_prims": list(self.no_occluder)}


class LodFilter(_HairFilter):
    """Hair-count level of detail with a fade band and a width boost."""

    name = "lod"

    def __init__(self, source, diagnostics, view, settings: FilterSettings, fallback_width_px: float = 1.0):
        super().__init__(source, diagnostics, view)
        self.settings = settings
        self.fallback_width_px = fallback_width_px
        self.fraction_sum = 0.0

    def filter_hair(self, hair: HairPrim) -> HairPrim:
        if hair.curve_count == 0:
            return hair
        s = self.settings
        params = _core.LodParams(hairs_per_pixel=s.lod_hairs_per_pixel, max_width_px=s.lod_max_width_px,
                                 band=s.lod_band, min_fraction=s.lod_min_fraction, cell_px=s.lod_cell_px,
                                 seed=s.lod_seed)
        weight, boost, _fraction, st = _core.lod_curves(
            *self._camera(hair, widths=True), params, fallback_width_px=self.fallback_width_px,
            width_scale=width_multiplier(hair), weight=hair.curve_weight)
        self._count(st)
        self.fraction_sum += float(st.mean_fraction) * int(st.judged)
        scale = boost if hair.curve_width_scale is None else boost * hair.curve_width_scale
        return _copy(hair, curve_weight=weight, curve_width_scale=np.ascontiguousarray(scale, np.float32))

    def own_stats(self) -> dict:
        judged = self.counts["judged"]
        return {"hairs_lod_dropped": self.counts["dropped"], "hairs_lod_faded": self.counts["faded"],
                "lod_mean_fraction": round(self.fraction_sum / judged, 4) if judged else 1.0}


def render_filters(view, settings: FilterSettings | None = None, options=None) -> list:
    """The clip -> cull -> LOD chain for one view, as ``f(index, diagnostics) -> index`` callables.

    ``options`` (render.delegate.RenderOptions) tells how wide hair without widths and sub-pixel hair
    draw, so that clipping's margin and LOD's widths match what the tessellator will do.
    """
    s = settings or FilterSettings()
    min_w = float(getattr(options, "min_width_px", 0.0) or 0.0)
    fallback_px = max(min_w, float(getattr(options, "fallback_width_px", 1.0) or 0.0))
    out = []
    if s.clip:
        margin = s.clip_margin_px + 0.5 * max(min_w, fallback_px)
        out.append(lambda index, diag: ClipFilter(index, diag, view, margin))
    if s.cull:
        out.append(lambda index, diag: CullFilter(index, diag, view, s.cull_angles, s.cull_mean_normal,
                                                  s.cull_max_visibility))
    if s.lod:
        out.append(lambda index, diag: LodFilter(index, diag, view, s, fallback_px))
    return out


def apply_filters(index, diagnostics: Diagnostics, view, settings: FilterSettings | None = None, options=None):
    """Wraps a built scene index in the render filters for ``view``."""
    for make in render_filters(view, settings, options):
        index = make(index, diagnostics)
    return index


def filter_stats(index) -> dict:
    """The filters' counts (zeros when the index has none), ready for --json-stats."""
    fn = getattr(index, "filter_stats", None)
    try:
        stats = fn() if callable(fn) else {}
    except AttributeError:
        stats = {}
    out = {"hairs_clipped": 0, "hairs_culled": 0, "hairs_cull_faded": 0, "hairs_lod_dropped": 0,
           "hairs_lod_faded": 0, "lod_mean_fraction": 1.0, "cull_unbaked_prims": [], "cull_baked_prims": 0,
           "cull_no_occluder_prims": [],
           "time_s": {}}
    out.update(stats)
    return out
