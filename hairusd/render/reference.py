"""The reference render (`hairusd render --reference`): the ground truth the fast path approximates.

Every hair (no clipping, culling or LOD), fine uniform tessellation, exact compositing (no early
termination), 16 samples per pixel, and self-shadowing from the exact shadow oracle
(render/shadow_oracle.py: rays through the actual fibres at their widths, meshes opaque) instead of the
baked sphere model. It runs the same delegate and the same shading code as the fast path, so the
difference between the two images is the approximations alone.

How the oracle's light fractions reach the shading without a change to the core: the core multiplies
each light's Kajiya-Kay terms by the sphere model's exp(-optical x penetration(n, L, depth)), with n and
depth per control point, blended along the curve by its basis. With n the direction to the light, the
penetration is the depth itself, so a control point's depth -ln(f) / optical carries its light
fraction f exactly, towards one light. So that every vertex the reference draws has its own fraction,
each prim is rewritten with its segments cut at those vertices (render/reference_curves.py: the same
curves as Bezier or linear pieces, drawn one piece per segment), whose piece ends are control points on
the curve. The reference then renders one pass per light with that light alone and every vertex's
fraction towards it (ORACLE_SAMPLES rays each; a dome's pass carries its mean occlusion over the sphere,
as its ambient term takes it, traced at the original segments' ends and linear in between), and sums
the passes' colour: coverage, depth and ids are the same in every pass. What this cannot do: the
fraction is per vertex (the raster interpolates the shaded colour between vertices, as everywhere);
fractions below SHADOW_FLOOR read as SHADOW_FLOOR; a positional light is a point (no penumbra); meshes
are shaded unshadowed, as before (the core takes no per-triangle light fraction).

The older 128^3 voxel march (``_core.ShadowVolume``, which the delegate still accepts) is no longer
built here: nothing in the product or its tools calls it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from hairusd.render.delegate import FrameResult, HairRenderDelegate, RenderOptions
from hairusd.render.lights import LIGHT_CODES
from hairusd.render.view import View
from hairusd.prims import HairPrim, LightPrim

REFERENCE_SPP = 16
REFERENCE_SUBDIVISIONS = 8  # pieces per segment, uniform
ORACLE_SAMPLES = 4  # rays per vertex and light (the disk of the fibre's radius; a pixel averages many vertices)
SHADOW_FLOOR = 1e-4  # the least light fraction the sphere model's depth in [0, 1] carries


def reference_options(base: RenderOptions | None = None) -> RenderOptions:
    base = base or RenderOptions()
    return dataclasses.replace(base, adaptive=False, fixed_subdivisions=REFERENCE_SUBDIVISIONS,
                               early_termination=False, min_width_px=0.0,
                               occlusion_culling=False)


# ---- the reference's self-shadowing: the exact oracle, one pass per light ---------------------------

class _LightPass:
    """The scene as one pass sees it: one light, and hair prims carrying their light fractions as a
    sphere-model bake; everything else passes through."""

    def __init__(self, source, light: LightPrim, hair: list[HairPrim]):
        self._source, self._light, self._hair = source, light, hair

    def __getattr__(self, name):
        return getattr(self._source, name)

    def lights(self) -> list[LightPrim]:
        return [self._light]

    def hair_prims(self) -> list[HairPrim]:
        return self._hair


def _frame_with_z(z: np.ndarray) -> np.ndarray:
    """A 3x3 orthonormal frame whose third row is the unit vector z."""
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def reference_lights(scene, view: View) -> list[LightPrim]:
    """The lights the renderer shades with: the stage's, or (a stage without any it can use) the
    delegate's default key and fill, as world-space LightPrims."""
    lights = [li for li in scene.lights() if li.kind in LIGHT_CODES]
    if lights:
        return lights
    delegate = HairRenderDelegate(view)
    delegate.sync_lights([], scene.diagnostics)  # says once that the stage has no lights
    cam_to_world = np.linalg.inv(view.world_to_camera)
    kinds = {code: kind for kind, code in LIGHT_CODES.items()}
    out = []
    for li in delegate.lights:
        z = np.asarray(li["direction"], np.float64) @ cam_to_world[:3, :3]
        m = np.eye(4)
        m[:3, :3] = _frame_with_z(z / np.linalg.norm(z))
        m[3, :3] = np.asarray(li["position"], np.float64) @ cam_to_world[:3, :3] + cam_to_world[3, :3]
        out.append(LightPrim(path=li["path"], kind=kinds[li["kind"]], to_world=m, color=tuple(li["radiance"]),
                             intensity=1.0, exposure=0.0))
    return out


def _receiver_density(hair: HairPrim) -> np.ndarray:
    """(C,) each curve's hairtype shadow density: the core multiplies the sphere model's optical depth by it."""
    from hairusd.scene.filters import hairtype_values_per_curve

    dens = hairtype_values_per_curve(hair, "shadow_density")
    return np.ones(hair.curve_count, np.float32) if dens is None else dens


def encode_light_fraction(hair: HairPrim, fraction: np.ndarray, light) -> HairPrim:
    """A copy of the prim whose sphere-model bake carries ``fraction`` (per control point) towards
    ``light`` (a shadow_oracle.Light, None for a dome): normal = the direction to the light (object
    space), depth = -ln(fraction) / optical, so that the core's attenuation is the fraction."""
    curve = np.repeat(np.arange(hair.curve_count), hair.counts)
    density = _receiver_density(hair).astype(np.float64)
    least = float(density[density > 0].min()) if (density > 0).any() else 1.0
    scale = -np.log(SHADOW_FLOOR) / least  # every fraction down to the floor fits a depth in [0, 1]
    optical = scale * density[curve]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(optical > 0, -np.log(np.clip(fraction, SHADOW_FLOOR, 1.0)) / optical, 0.0)
    m = hair.to_world
    if light is None or light.direction is not None:
        to_light = np.broadcast_to(np.array([0.0, 0.0, 1.0]) if light is None else light.direction, (len(curve), 3))
    else:
        to_light = light.position[None, :] - (hair.points.astype(np.float64) @ m[:3, :3] + m[3, :3])
    try:
        normal = to_light @ np.linalg.inv(m[:3, :3])  # directions: v_world = v_obj @ M
    except np.linalg.LinAlgError:
        normal = np.array(to_light)
    normal = np.nan_to_num(normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300))
    return dataclasses.replace(hair, self_shadow_normal=np.ascontiguousarray(normal, np.float32),
                               self_shadow_depth=np.ascontiguousarray(np.clip(depth, 0.0, 1.0), np.float32),
                               self_shadow_scale=float(scale))


def end_fractions(oracle, hair: HairPrim, cut, light) -> np.ndarray:
    """(E,) the light fraction at every piece end of ``cut`` (reference_curves.CutCurves of ``hair``):
    traced at each end for a light (ORACLE_SAMPLES rays), at every segment's ends for a dome (its
    occlusion is smooth along a hair) and linear in the parameter in between."""
    from hairusd.render.shadow_oracle import evaluate_world

    if light is not None:
        pos, tangent, radius = evaluate_world(hair, cut.end_curve, cut.end_u)
        return oracle.light_fraction(pos, light, radius, tangent, ORACLE_SAMPLES)
    last = np.r_[cut.end_curve[1:] != cut.end_curve[:-1], True]
    coarse = (cut.end_u == np.round(cut.end_u)) | last
    pos, tangent, radius = evaluate_world(hair, cut.end_curve[coarse], cut.end_u[coarse])
    f = oracle.dome_fraction(pos, radius, tangent)
    key = cut.end_curve.astype(np.float64) * (float(cut.end_u.max(initial=0.0)) + 2.0) + cut.end_u
    return np.interp(key, key[coarse], f)


def oracle_for(scene):
    """The exact shadow oracle of a scene's hair and meshes (warns about prims without widths)."""
    from hairusd.errors import InputError
    from hairusd.render.shadow_oracle import ShadowOracle

    thin = [h.path for h in scene.hair_prims() if h.widths is None]
    if thin:
        more = f" and {len(thin) - 1} more prim(s)" if len(thin) > 1 else ""
        scene.diagnostics.warn(f"--reference: {thin[0]}{more} without widths cast no shadow in the reference")
    try:
        return ShadowOracle.from_prims(scene.hair_prims(), scene.meshes())
    except ImportError as exc:  # the extra is not installed: a usage error, on one line
        raise InputError(f"--reference: {exc}") from exc


def render_reference(scene, view: View, options: RenderOptions | None = None, spp: int = REFERENCE_SPP,
                     progress=None, hairtype_tables: dict | None = None) -> FrameResult:
    """The reference frame: reference_options, at least REFERENCE_SPP, and the oracle's shadows (one
    render pass per light, colours summed, every vertex with its own light fraction: see the module
    docstring)."""
    import time

    from hairusd.render.frame import render_scene
    from hairusd.render.reference_curves import at_points, cut_curves
    from hairusd.render.shadow_oracle import light_from_prim

    options = reference_options(options)
    pieces = max(1, int(options.fixed_subdivisions))
    options = dataclasses.replace(options, fixed_subdivisions=1, self_shadow="bake", exact_self_shadow=True)
    t0 = time.perf_counter()
    oracle = oracle_for(scene)
    prims = scene.hair_prims()
    cuts = [cut_curves(h, pieces) for h in prims]
    lights = reference_lights(scene, view)
    passes = []
    for light in lights:
        target = light_from_prim(light)
        hair = [encode_light_fraction(c.hair, at_points(c, end_fractions(oracle, h, c, target)), target)
                for h, c in zip(prims, cuts)]
        passes.append((light, hair))
    t_oracle = time.perf_counter() - t0
    results = [render_scene(_LightPass(scene, light, hair), view, options, spp=max(spp, REFERENCE_SPP),
                            progress=progress if k == len(passes) - 1 else None, hairtype_tables=hairtype_tables)
               for k, (light, hair) in enumerate(passes)]
    return _sum_passes(results, [li.kind != "dome" for li in lights], t_oracle)


def _sum_passes(results: list[FrameResult], direct: list[bool], t_oracle: float) -> FrameResult:
    """One frame from the per-light passes: colours summed; alpha, depth and ids of the first pass; the
    selfShadow AOV of the first non-dome light's pass."""
    first = results[0]
    rgba = first.rgba.copy()
    for r in results[1:]:
        rgba[..., :3] += r.rgba[..., :3]
    key = next((r for r, d in zip(results, direct) if d), first)
    times = {}
    for r in results:
        for k, v in r.stats.get("times", {}).items():
            times[k] = times.get(k, 0.0) + v
    times["reference_shadows"] = t_oracle
    stats = dict(first.stats, times=times, reference_passes=len(results))
    return FrameResult(rgba, first.depth, first.hair_id, key.transmittance, stats)
