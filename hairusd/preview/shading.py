"""The preview's shaded view: every drawn hair point shaded by the render's own vertex shading.

Per prim a core HairBatch is built as the render delegate builds it (``delegate.hair_batch`` with the
prim's ``hairtype_tables``, ``set_fiber_shading`` for the fibre model, the bake's self-shadow where the prim
has one), and ``_core.shade_points`` (src/shading/point_shading.hpp) shades the gathered points
(preview/data.py: positions, tangents, curve and curve parameter, baked normal and depth) for the
preview camera under the stage's lights as the delegate's core records have them (``sync_lights``),
with the key light replaced by the one the user moves. The points' linear radiance is encoded to
8-bit sRGB as the render's PNG encodes an opaque pixel (clamped to [0, 1], exposure 1, no tone
curve), straight into the drawn colour array. A hairtype's artist controls are edited on its record
(``HairType.controls``) and reach the shading through ``set_fiber_shading`` again (``refresh``).
While the light is dragged the key is shaded at a stride along each hair (``DRAG_SHADE_STRIDE``: the
points between take the radiance linear between their shaded neighbours, in the core), and the window
may draw a thinner set of hairs (``for_buffers``: the same core batches over other drawn points).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from hairusd import _core
from hairusd.defaults import SELF_SHADOW_SCALE
from hairusd.preview.data import HairBuffers, key_light
from hairusd.prims import HairPrim, LightPrim
from hairusd.render.delegate import (
    HairRenderDelegate,
    hair_batch,
    hairtype_tables,
    self_shadow_method,
    set_fiber_shading,
    shading_model,
)
from hairusd.render.lights import core_lights
from hairusd.render.view import View

PREVIEW_KEY = "(preview key)"  # the key light the preview adds where the stage has only domes
DRAG_SHADE_STRIDE = 4  # while the light is dragged: every 4th point along a hair shaded, the rest interpolated


def _rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) rotation (column vectors) taking unit a onto unit b, about their common perpendicular."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:  # opposite: half a turn about any perpendicular
        p = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        p /= np.linalg.norm(p)
        return 2.0 * np.outer(p, p) - np.eye(3)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def moved_key(lights: list[LightPrim], direction: np.ndarray, centre: np.ndarray | None,
              add: bool = True) -> tuple[list, str | None]:
    """The stage's lights with its key light (data.key_light's: the first non-dome light) turned about the
    centre of what is drawn so that it lies in ``direction`` (world, towards the light): a distant light's
    direction set, a positional light moved on its sphere about the centre and turned with it (its size,
    intensity and shaping kept). A stage with lights but no key (domes only) gets, with ``add``, a
    distant one of radiance 1 (the delegate's default key's), else none (lights unchanged, key None).
    Returns (lights, the key's path); a stage without lights: ([], None), for the delegate's default key
    and fill."""
    if not lights:
        return [], None
    c = np.zeros(3) if centre is None else np.asarray(centre, np.float64)
    d = np.asarray(direction, np.float64) / np.linalg.norm(direction)
    found = key_light(lights, c)
    if found is None and not add:
        return list(lights), None
    if found is None:
        right = np.cross(d, [0.0, 1.0, 0.0] if abs(d[1]) < 0.9 else [1.0, 0.0, 0.0])
        right /= np.linalg.norm(right)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = right, np.cross(d, right), d
        key = LightPrim(path=PREVIEW_KEY, kind="distant", to_world=m, color=(1.0, 1.0, 1.0), intensity=1.0,
                        exposure=0.0)
        return [key, *lights], PREVIEW_KEY
    old, path = found
    R = _rotation(old, d).T  # row vectors: p' = (p - c) R^T + c
    about = np.eye(4)
    about[:3, :3] = R
    about[3, :3] = c - c @ R
    out = [dataclasses.replace(li, to_world=li.to_world @ about) if li.path == path else li for li in lights]
    return out, path


def camera_view(world_to_camera: np.ndarray, ortho: bool) -> View:
    """A View carrying what the shading reads of a camera: its transform and kind."""
    return View(width=1, height=1, world_to_camera=np.asarray(world_to_camera, np.float64), sx=1.0, sy=1.0, cx=0.0,
                cy=0.0, ortho=bool(ortho), near=0.1, far=1e6, camera_path="(preview)")


@dataclasses.dataclass
class _Prim:
    hair: HairPrim
    tables: object
    batch: _core.HairBatch
    start: int
    end: int
    baked: bool
    points: _core.PointSet  # its drawn points [start, end) of the buffers, as shade_points takes them
    shared: bool = False  # its batch is another PointShading's (for_buffers): that one rebuilds its rows


def _point_set(h: HairBuffers, start: int, end: int, baked: bool) -> _core.PointSet:
    """The drawn points [start, end) of the buffers (views, not copies), with the bake's inputs where baked."""
    s = slice(start, end)
    return _core.PointSet(h.points[s], h.tangents[s], h.curve[s], h.u[s], normals=h.normals[s] if baked else None,
                          depths=h.depth[s] if baked else None)


class PointShading:
    """The shaded view's state: a core batch per drawn prim, the stage's lights, the shading model."""

    def __init__(self, hair_prims: list[HairPrim], buffers: HairBuffers, lights: list[LightPrim], bound,
                 *, shading: str = "fiber", diagnostics=None):
        self.model = shading_model(shading)
        self.buffers = buffers
        self.stage_lights = list(lights)
        self.bound = bound
        self.diagnostics = diagnostics
        self.times: dict[str, float] = {}
        self.hair_prims = hair_prims
        self.prims = [self._new_prim(index, start, end) for index, start, end in buffers.prim_ranges]
        self._init_state()

    def _init_state(self) -> None:
        self._delegate = HairRenderDelegate(camera_view(np.eye(4), False))
        self.key_path: str | None = None
        # a stage whose lights are domes only: the preview adds a key light once the user turns one (until
        # then it shades with the stage's lights, as the render does)
        self.add_key = False
        self._version = 0  # bumped when the controls change: the cached other lights' share is stale
        self._rest, self._rest_key = None, None
        # per prim (n, _core.POINT_EYE_TERMS) float32: the eye terms for the camera of _rest_key, written at
        # a stride (1: every point) or not yet (None)
        self._terms: list | None = None
        self._terms_stride: int | None = None

    def _new_prim(self, index: int, start: int, end: int) -> _Prim:
        """A drawn prim's core batch as the delegate builds it, with the bake's self-shadow and fibre rows."""
        hair = self.hair_prims[index]
        tables = hairtype_tables(hair, self.diagnostics)
        batch = hair_batch(hair, np.eye(4), tables)
        baked = self_shadow_method("auto", hair) == "bake"
        if baked:
            batch.set_self_shadow(hair.self_shadow_normal, hair.self_shadow_depth,
                                  float(hair.self_shadow_scale or SELF_SHADOW_SCALE))
        p = _Prim(hair, tables, batch, start, end, baked, _point_set(self.buffers, start, end, baked))
        self._set_fiber(p)
        return p

    def for_buffers(self, buffers: HairBuffers) -> "PointShading":
        """The same shading over other drawn points of the same prims (a thinner set of hairs): it shares
        this one's core batches, lights and model, with its own cache of the other lights' share."""
        other = object.__new__(PointShading)
        other.model, other.buffers, other.stage_lights = self.model, buffers, self.stage_lights
        other.bound, other.diagnostics, other.times = self.bound, self.diagnostics, {}
        other.hair_prims = self.hair_prims
        by_index = {index: p for p, (index, _, _) in zip(self.prims, self.buffers.prim_ranges)}
        # (a prim with few hairs may be drawn at one decimation step and not at another: its own batch)
        other.prims = [dataclasses.replace(by_index[i], start=start, end=end, shared=True,
                                           points=_point_set(buffers, start, end, by_index[i].baked)) if i in by_index
                       else other._new_prim(i, start, end) for i, start, end in buffers.prim_ranges]
        other._init_state()
        other.add_key = self.add_key
        return other

    def _set_fiber(self, p: _Prim) -> None:
        """The prim's fibre rows as the delegate's sync_hair sets them (the artist controls enter there)."""
        if self.model == "fiber":
            set_fiber_shading(p.batch, p.hair, p.tables, self.diagnostics)

    def refresh(self) -> None:
        """Rebuilds every prim's fibre rows from its hairtypes' records (after their controls changed), the
        shared batches' left to their owner, and forgets the cached other lights' share."""
        for p in self.prims:
            if not p.shared:
                self._set_fiber(p)
        self._version += 1

    @property
    def any_baked(self) -> bool:
        return any(p.baked for p in self.prims)

    def light_records(self, world_to_camera: np.ndarray, ortho: bool, key_direction: np.ndarray,
                      centre: np.ndarray | None) -> tuple[list, list]:
        """The core's camera-space light records of the stage's lights, key moved (moved_key), built by
        the render delegate's sync_lights (for a stage without lights its default key, turned to
        ``key_direction``, and fill), split into (the key light's, the others')."""
        lights, self.key_path = moved_key(self.stage_lights, key_direction, centre, add=self.add_key)
        d = self._delegate
        d.view = camera_view(world_to_camera, ortho)
        d.sync_lights(lights, bound=self.bound)
        if not lights:  # the delegate's default key, in camera space: towards the user's key light
            self.key_path = d.lights[0]["path"]
            to_cam = np.asarray(world_to_camera, np.float64)[:3, :3]
            k = np.asarray(key_direction, np.float64) @ to_cam
            d.lights[0] = dict(d.lights[0], direction=(k / np.linalg.norm(k)).tolist())
            d.core_lights = core_lights(d.lights)
        is_key = [li.get("path") == self.key_path for li in d.lights]
        return ([c for c, k in zip(d.core_lights, is_key) if k], [c for c, k in zip(d.core_lights, is_key) if not k])

    def light_paths(self) -> list[str]:
        """The lights shading the view (their paths, one per authored light, the key first)."""
        seen = []
        for li in self._delegate.lights:
            if li.get("path") not in seen:
                seen.append(li.get("path"))
        return seen

    def shade_with(self, world_to_camera: np.ndarray, ortho: bool, lights: list, base: list | None = None,
                   srgb8: np.ndarray | None = None, stride: int = 1, eye_terms: list | None = None,
                   reuse: bool = False) -> list[np.ndarray]:
        """Each drawn prim's linear RGB (its points, (n, 3)) under ``lights`` (core records), plus ``base``
        (one array per prim) where given; ``srgb8`` (P, 3) uint8 takes the 8-bit sRGB codes in place;
        ``stride`` > 1 shades every stride-th point along each hair and interpolates the rest;
        ``eye_terms`` (one (n, _core.POINT_EYE_TERMS) float32 per prim, fibre model): the terms that
        depend on the camera and not the lights, written, or read where ``reuse`` (_core.shade_points)."""
        w2c = np.ascontiguousarray(world_to_camera, np.float64)
        out = []
        for i, p in enumerate(self.prims):
            s = slice(p.start, p.end)
            out.append(_core.shade_points(p.batch, p.points, w2c, lights, ortho=ortho,
                                          srgb8=srgb8[s] if srgb8 is not None else None,
                                          base=base[i] if base is not None else None, stride=stride,
                                          eye_terms=eye_terms[i] if eye_terms is not None else None,
                                          reuse_eye_terms=reuse and eye_terms is not None))
        return out

    def shade(self, world_to_camera: np.ndarray, ortho: bool, key_direction: np.ndarray, centre: np.ndarray | None,
              srgb8: np.ndarray | None = None, stride: int = 1) -> np.ndarray:
        """Linear RGB (P, 3) of every drawn point under the stage's lights with the key turned to
        ``key_direction``; ``srgb8`` (P, 3) uint8, when given, takes the 8-bit sRGB codes in place. The
        shading is a sum over the lights: the other lights' share is shaded once per camera and
        controls (cached), and each key move shades the key light alone on top of it, at ``stride``
        along each hair (shade_with), with the terms that depend on the camera alone kept from the
        first shading for this camera (the same result, less work)."""
        t0 = time.perf_counter()
        key, rest = self.light_records(world_to_camera, ortho, key_direction, centre)
        w2c = np.ascontiguousarray(world_to_camera, np.float64)
        cache_key = (w2c.tobytes(), bool(ortho), self._version)
        self.times["lights"] = time.perf_counter() - t0
        if self._rest_key != cache_key:
            t1 = time.perf_counter()
            if self.model == "fiber" and self._terms is None:
                k = _core.POINT_EYE_TERMS
                self._terms = [np.empty((p.end - p.start, k), np.float32) for p in self.prims]
            self._terms_stride = 1 if rest and self._terms is not None else None
            self._rest = self.shade_with(w2c, ortho, rest, eye_terms=self._terms) if rest else None
            self._rest_key = cache_key
            self.times["others"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        # the eye terms of the points shaded here were written for this camera: every point's, or this stride's
        reuse = self._terms_stride in (1, stride)
        parts = self.shade_with(w2c, ortho, key, self._rest, srgb8, stride, self._terms, reuse)
        if not reuse and self._terms is not None:
            self._terms_stride = stride
        self.times["key"] = time.perf_counter() - t1
        self.times["shade"] = time.perf_counter() - t0
        if not parts:
            return np.zeros((0, 3), np.float32)
        return parts[0] if len(parts) == 1 else np.concatenate(parts)
