"""The exact shadow oracle: visibility ray-traced through the actual fibres (the `reference` extra).

Ground truth for every self-shadow method and for `hairusd render --reference`. Each hair is a tube of
its authored width around its curve, in world space with its prim's transform; every mesh is opaque.
The tracing is Mitsuba 3's (its ``llvm_ad_rgb`` variant: Dr.Jit's LLVM backend, vectorised and
multi-threaded over all rays at once, Embree underneath), never the runtime's: ``pip install
'hairusd[reference]'``, and Mitsuba's LLVM backend needs a libLLVM (Debian's ``libllvm15`` or later).

Geometry, exactly:
- a cubic segment of any basis (Bezier, Catmull-Rom, B-spline; pinned, nonperiodic or periodic) is a
  cubic polynomial: the core's evaluator samples its position and width at four parameters and one
  4x4 solve gives the uniform B-spline control points (and radii, half the width) that reproduce both
  exactly, for Mitsuba's ``bsplinecurve`` (Embree's round B-spline: a sphere of the radius swept along
  the curve, each segment cut flat at its ends, no end caps; a control radius may be negative where
  the width tapers, the radius function stays exact). One curve per segment: Catmull-Rom and Bezier
  curves are not C2, so their segments do not chain into one B-spline;
- a linear segment is Mitsuba's ``linearcurve`` (a cone between spheres at its ends: round joints),
  cut into pieces at most LINEAR_MAX_ASPECT radii long (Embree's cone test loses rays on longer ones);
- widths are the authored ones times the hairtype's widthScale (and the scene filters' width scale,
  as drawn), scaled by the cube root of the transform's determinant; a prim without widths casts no
  shadow (the renderer draws it a pixel wide, which has no size in the world);
- opacity is not used: a fibre is opaque, a ray escapes or it does not.

The light fraction of a point p on a fibre of radius r (tangent T) towards a light is the fraction of
``samples`` rays that reach the light: the rays start on the disk of radius r around p perpendicular to
the direction L to the light (a fixed area-uniform spiral, turned per point, its first axis across
the fibre as the light sees it), each moved along L until it is outside the fibre's own local
cylinder (axis T through p, radius r), so that the fibre does not shadow itself; every other fibre,
the fibre's own other parts and every mesh block. A distant light's rays are infinite, a positional
light's stop at the light's position (a point: no penumbra). A point with radius 0 (a skin point)
casts a single ray. A ray that starts inside a tube does not see that tube (Embree's round curves
report no hit from inside: 0.015% of random rays from inside a bent segment did), which only matters
where fibres interpenetrate, or where a light runs within 1/64 rad of a fibre (the start stays inside).
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np

from hairusd import _core
from hairusd.scene.filters import width_multiplier

EXTRA_HINT = "the shadow oracle needs Mitsuba 3: pip install 'hairusd[reference]'"
VARIANT = "llvm_ad_rgb"
DEFAULT_SAMPLES = 16  # rays per point (the disk of the fibre's radius)
DOME_DIRECTIONS = 32  # directions over the sphere for a dome light's occlusion
LINEAR_MAX_ASPECT = 128.0  # linear segments are cut into pieces no longer than this x their radius
MAX_RAYS_PER_CALL = 1 << 22  # rays traced in one vectorised call (memory bound, ~100 MB of arrays)
_GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
# uniform cubic B-spline basis at t = 0, 1/3, 2/3, 1 (rows: t, columns: control point); its inverse
# maps four curve samples to the control points that reproduce the cubic through them
_T4 = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_BSPLINE_AT_T4 = np.stack([(1 - _T4) ** 3, 3 * _T4 ** 3 - 6 * _T4 ** 2 + 4, -3 * _T4 ** 3 + 3 * _T4 ** 2 + 3 * _T4 + 1,
                           _T4 ** 3], axis=1) / 6.0
_SAMPLES_TO_BSPLINE = np.linalg.inv(_BSPLINE_AT_T4)


def _mitsuba():
    """Mitsuba with its LLVM variant set (imported on first use: it belongs to an extra)."""
    try:
        import mitsuba as mi
    except ImportError as exc:
        raise ImportError(EXTRA_HINT) from exc
    if mi.variant() != VARIANT:
        try:
            mi.set_variant(VARIANT)
        except Exception as exc:  # no libLLVM: Dr.Jit's LLVM backend is unavailable
            raise ImportError(f"the shadow oracle needs Mitsuba 3's {VARIANT} variant, which needs a libLLVM "
                              f"(e.g. Debian's libllvm15): {exc}") from exc
    return mi


@dataclass
class Light:
    """A light as the oracle sees it, in world space: ``direction`` towards a distant light (unit), or
    the ``position`` of a positional one."""

    direction: np.ndarray | None = None
    position: np.ndarray | None = None

    @classmethod
    def distant(cls, direction) -> "Light":
        d = np.asarray(direction, np.float64)
        return cls(direction=d / np.linalg.norm(d))

    @classmethod
    def point(cls, position) -> "Light":
        return cls(position=np.asarray(position, np.float64))


def light_from_prim(light) -> Light | None:
    """A LightPrim's oracle light: distant along its +Z, sphere/disk/rect/cylinder at its origin; None
    for a dome (``dome_directions``) and anything else."""
    if light.kind == "distant":
        return Light.distant(light.to_world[2, :3])
    if light.kind in ("sphere", "disk", "rect", "cylinder"):
        return Light.point(light.to_world[3, :3])
    return None


def dome_directions(count: int = DOME_DIRECTIONS) -> np.ndarray:
    """(count, 3) unit directions evenly over the sphere (Fibonacci), for a dome's occlusion."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = _GOLDEN_ANGLE * np.arange(count)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


# ---- fibres: a prim's curves as B-spline / linear segments in world space ---------------------------

def control_point_params(hair) -> tuple[np.ndarray, np.ndarray]:
    """(N,) each control point's curve and (N,) its curve parameter: where the curve passes the point
    (Catmull-Rom, linear, Bezier's end points) or the point's Greville abscissa (B-spline, Bezier's
    handles), clipped to the curve's parameter range."""
    t, b, w = hair.codes
    counts = hair.counts.astype(np.int64)
    nseg = _core.segment_counts(hair.counts, t, b, w).astype(np.float64)
    curve = np.repeat(np.arange(len(counts), dtype=np.int32), counts)
    start = np.repeat(np.cumsum(counts) - counts, counts)
    i = (np.arange(int(counts.sum())) - start).astype(np.float64)
    if hair.curve_type == "linear":
        u = i
    elif hair.basis == "bezier":
        u = i / 3.0
    elif hair.wrap == "pinned":
        u = i
    else:  # catmullRom / bspline, nonperiodic or periodic: point i is the curve's at u = i - 1
        u = i - 1.0
    top = nseg[curve]
    if hair.wrap == "periodic":
        u = np.mod(u, np.maximum(top, 1.0))
    return curve, np.ascontiguousarray(np.clip(u, 0.0, top), np.float32)


def _transform_scale(m: np.ndarray) -> float:
    return float(abs(np.linalg.det(m[:3, :3])) ** (1.0 / 3.0))


def evaluate_world(hair, curve: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-space positions (M, 3), unit tangents (M, 3) and radii (M,) of a prim's curves at samples
    (curve, u): the radius is half the drawn width (authored x hairtype/filter width scale)."""
    t, b, w = hair.codes
    curve = np.ascontiguousarray(curve, np.int32)
    u = np.ascontiguousarray(u, np.float32)
    pos, dpos = _core.evaluate(hair.points, 3, hair.counts, t, b, w, curve, u, True)
    m = hair.to_world
    with np.errstate(invalid="ignore"):  # NaN points (counted and warned about by scene.validate) stay NaN
        world = pos.astype(np.float64) @ m[:3, :3] + m[3, :3]
        tangent = dpos.astype(np.float64) @ m[:3, :3]
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-300)
    if hair.widths is None:
        radius = np.zeros(len(u))
    else:
        width, _ = _core.evaluate(np.ascontiguousarray(hair.widths.values.reshape(-1), np.float32),
                                  hair.widths.interp_code, hair.counts, t, b, w, curve, u)
        radius = 0.5 * width.reshape(-1).astype(np.float64) * _transform_scale(m)
        mult = width_multiplier(hair)
        if mult is not None:
            radius *= mult[curve]
    return world, tangent, radius


def fibre_segments(hair) -> tuple[np.ndarray, np.ndarray]:
    """A prim's segments in world space: (S, 4, 4) B-spline control points (x, y, z, radius) of its
    cubic segments, or (S, 2, 4) end points of its linear ones; segments with a non-finite value and
    prims without widths give none."""
    t, b, w = hair.codes
    nseg = _core.segment_counts(hair.counts, t, b, w).astype(np.int64)
    per = 4 if hair.curve_type == "cubic" else 2
    if hair.widths is None or nseg.sum() == 0:
        return np.zeros((0, 4, 4), np.float32), np.zeros((0, 2, 4), np.float32)
    curve = np.repeat(np.arange(len(nseg), dtype=np.int32), nseg)
    seg = np.arange(int(nseg.sum())) - np.repeat(np.cumsum(nseg) - nseg, nseg)
    ts = _T4 if per == 4 else np.array([0.0, 1.0])
    u = (seg[:, None] + ts[None, :]).reshape(-1)
    pos, _, radius = evaluate_world(hair, np.repeat(curve, per), u)
    rows = np.concatenate([pos, radius[:, None]], axis=1).reshape(-1, per, 4)
    if per == 4:
        rows = np.einsum("kj,sjc->skc", _SAMPLES_TO_BSPLINE, rows)
    rows = rows[np.isfinite(rows).all(axis=(1, 2))]
    if per == 4:
        return rows.astype(np.float32), np.zeros((0, 2, 4), np.float32)
    return np.zeros((0, 4, 4), np.float32), _split_long(rows).astype(np.float32)


def _split_long(rows: np.ndarray) -> np.ndarray:
    """Linear segments (S, 2, 4) cut into equal pieces no longer than LINEAR_MAX_ASPECT x their larger
    radius (at most 64 pieces): the same polyline, but Embree's cone test misses up to 7% of the rays
    that cross a segment 6000 radii long (0 at 170)."""
    length = np.linalg.norm(rows[:, 1, :3] - rows[:, 0, :3], axis=1)
    radius = np.maximum(np.abs(rows[:, :, 3]).max(axis=1), 1e-30)
    pieces = np.clip(np.ceil(length / (LINEAR_MAX_ASPECT * radius)), 1, 64).astype(np.int64)
    if (pieces == 1).all():
        return rows
    src = np.repeat(np.arange(len(rows)), pieces)
    j = (np.arange(int(pieces.sum())) - np.repeat(np.cumsum(pieces) - pieces, pieces)).astype(np.float64)
    t0, t1 = j / pieces[src], (j + 1) / pieces[src]
    a, b = rows[src, 0], rows[src, 1]
    return np.stack([a + t0[:, None] * (b - a), a + t1[:, None] * (b - a)], axis=1)


def mesh_triangles(meshes) -> tuple[np.ndarray, np.ndarray]:
    """Every mesh's world-space vertices (V, 3) and triangles (T, 3), concatenated."""
    verts, tris, base = [], [], 0
    for mesh in meshes:
        if not len(mesh.triangles):
            continue
        world = mesh.points.astype(np.float64) @ mesh.to_world[:3, :3] + mesh.to_world[3, :3]
        verts.append(world)
        tris.append(mesh.triangles.astype(np.int64) + base)
        base += len(world)
    if not verts:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    v = np.concatenate(verts)
    t = np.concatenate(tris)
    t = t[np.isfinite(v[t]).all(axis=(1, 2))]
    return v.astype(np.float32), t.astype(np.uint32)


# ---- the traced scene and its queries --------------------------------------------------------------

def _curve_shape(mi, folder: str, kind: str, count: int, per: int):
    """A Mitsuba curve shape of ``count`` curves of ``per`` control points, all zero: Mitsuba reads
    curves from a file only, so the file holds the layout and the points are set afterwards."""
    path = os.path.join(folder, f"{kind}.txt")
    with open(path, "w") as f:
        f.write(("0 0 0 0\n" * per + "\n") * count)
    return mi.load_dict({"type": kind, "filename": path})


def _mesh_shape(mi, vertices: np.ndarray, triangles: np.ndarray):
    mesh = mi.Mesh("meshes", len(vertices), len(triangles))
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, np.float32).reshape(-1))
    params["faces"] = mi.UInt(np.ascontiguousarray(triangles, np.uint32).reshape(-1))
    params.update()
    return mesh


class ShadowOracle:
    """Fibres (B-spline and linear segments, world space) and opaque triangles in one Mitsuba scene, and
    batched visibility queries through it (every query is one vectorised trace per ~4M rays)."""

    def __init__(self, bspline: np.ndarray | None = None, linear: np.ndarray | None = None,
                 vertices: np.ndarray | None = None, triangles: np.ndarray | None = None):
        mi = _mitsuba()
        self._mi = mi
        parts = {"fibres": (bspline, "bsplinecurve", 4), "linear_fibres": (linear, "linearcurve", 2)}
        parts = {k: v for k, v in parts.items() if v[0] is not None and len(v[0])}
        shapes = {}
        with tempfile.TemporaryDirectory(prefix="hairusd-oracle-") as folder:
            for name, (rows, kind, per) in parts.items():
                shapes[name] = _curve_shape(mi, folder, kind, len(rows), per)
        if triangles is not None and len(triangles):
            shapes["meshes"] = _mesh_shape(mi, vertices, triangles)
        self.scene = mi.load_dict({"type": "scene", **shapes})
        if parts:
            params = mi.traverse(self.scene)
            for name, (rows, _, _) in parts.items():
                params[f"{name}.control_points"] = mi.Float(np.ascontiguousarray(rows, np.float32).reshape(-1))
            params.update()
        corners = [np.asarray(a, np.float64).reshape(-1, a.shape[-1])[:, :3] for a in (bspline, linear, vertices)
                   if a is not None and len(a)]
        extent = np.ptp(np.concatenate(corners), axis=0).max() if corners else 1.0
        self.epsilon = 1e-6 * max(float(extent), 1e-30)  # the rays' start offset along the light
        self.segments = sum(len(rows) for rows, _, _ in parts.values())
        self.triangles = 0 if triangles is None else len(triangles)

    @classmethod
    def from_prims(cls, hair_prims, meshes=()) -> "ShadowOracle":
        """The oracle of a scene's hair prims (their curves at their drawn widths) and meshes."""
        segs = [fibre_segments(h) for h in hair_prims]
        bspline = np.concatenate([s[0] for s in segs]) if segs else None
        linear = np.concatenate([s[1] for s in segs]) if segs else None
        vertices, triangles = mesh_triangles(meshes)
        return cls(bspline, linear, vertices, triangles)

    def unblocked(self, origins: np.ndarray, directions: np.ndarray, max_distance: np.ndarray | None = None) -> np.ndarray:
        """(R,) bool: whether each ray (origin, unit direction, up to max_distance or infinity) escapes."""
        mi = self._mi
        out = np.empty(len(origins), bool)
        for a in range(0, len(origins), MAX_RAYS_PER_CALL):
            o = np.ascontiguousarray(origins[a:a + MAX_RAYS_PER_CALL], np.float32)
            d = np.ascontiguousarray(directions[a:a + MAX_RAYS_PER_CALL], np.float32)
            ray = mi.Ray3f(mi.Point3f(*(mi.Float(o[:, k]) for k in range(3))),
                           mi.Vector3f(*(mi.Float(d[:, k]) for k in range(3))))
            if max_distance is not None:
                ray.maxt = mi.Float(np.ascontiguousarray(max_distance[a:a + MAX_RAYS_PER_CALL], np.float32))
            out[a:a + len(o)] = ~np.asarray(self.scene.ray_test(ray), bool)
        return out

    def light_fraction(self, points: np.ndarray, light: Light, radius: np.ndarray | None = None,
                       tangent: np.ndarray | None = None, samples: int = DEFAULT_SAMPLES, turn: float = 0.0) -> np.ndarray:
        """(N,) the light fraction of each point towards ``light`` (the module's definition): rays from
        the disk of the point's fibre radius (0 or None: one ray from the point), outside its own fibre
        (the local cylinder along ``tangent``); a non-finite point gets 1. ``turn`` turns every point's
        spiral (in turns), for calls that spread few samples each over the disk."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        n = len(points)
        radius = np.zeros(n) if radius is None else np.broadcast_to(np.asarray(radius, np.float64), (n,))
        tangent = np.zeros((n, 3)) if tangent is None else np.asarray(tangent, np.float64).reshape(n, 3)
        samples = max(1, int(samples)) if np.any(radius > 0) else 1
        out = np.ones(n)
        ok = np.isfinite(points).all(axis=1) & np.isfinite(radius)
        idx = np.flatnonzero(ok)
        step = max(1, MAX_RAYS_PER_CALL // samples)
        for a in range(0, len(idx), step):
            sel = idx[a:a + step]
            o, d, maxt = self._disk_rays(points[sel], radius[sel], tangent[sel], light, samples, sel + turn)
            out[sel] = self.unblocked(o, d, maxt).reshape(len(sel), samples).mean(axis=1)
        return out

    def _disk_rays(self, p, r, T, light: Light, samples: int, index: np.ndarray):
        """The rays of light_fraction for points p (n, 3): origins and directions (n * samples, 3), and
        the distances to the light (None for a distant light)."""
        n = len(p)
        if light.direction is not None:
            L = np.broadcast_to(light.direction, (n, 3)).astype(np.float64)
            dist = None
        else:
            to = light.position[None, :] - p
            dist = np.linalg.norm(to, axis=1)
            L = to / np.maximum(dist, 1e-300)[:, None]
        e1 = np.cross(L, T)  # across the fibre as the light sees it
        weak = np.linalg.norm(e1, axis=1) < 1e-6
        e1[weak] = np.cross(L[weak], np.where(np.abs(L[weak, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(L, e1)
        k = np.arange(samples)
        jitter = np.mod(index * 0.7548776662466927, 1.0)[:, None]  # stratified radii, shifted per point
        rho = np.sqrt((k[None, :] + jitter) / samples)  # an area-uniform spiral, turned per point
        theta = _GOLDEN_ANGLE * k[None, :] + 2 * np.pi * np.mod(index * 0.6180339887498949, 1.0)[:, None]
        f32 = np.float32  # the (n, samples, 3) arrays: in the rays' precision
        x = (r[:, None, None] * rho[..., None]).astype(f32) * (
            np.cos(theta).astype(f32)[..., None] * e1.astype(f32)[:, None] + np.sin(theta).astype(f32)[..., None] * e2.astype(f32)[:, None])
        h = _cylinder_exit(x, L.astype(f32), T.astype(f32), r.astype(f32)) + f32(self.epsilon)
        origins = p.astype(f32)[:, None, :] + x + h[..., None] * L.astype(f32)[:, None, :]
        dirs = np.broadcast_to(L[:, None, :], origins.shape)
        maxt = None if dist is None else np.maximum(dist[:, None] - h, 0.0).reshape(-1)
        return origins.reshape(-1, 3), dirs.reshape(-1, 3), maxt

    def dome_fraction(self, points: np.ndarray, radius: np.ndarray | None = None, tangent: np.ndarray | None = None,
                      directions: int = DOME_DIRECTIONS) -> np.ndarray:
        """(N,) the mean light fraction over ``directions`` directions evenly over the sphere (a dome
        light's occlusion, as the renderer's ambient dome term takes it: unweighted), one ray per
        direction, each from another place on the disk."""
        dirs = dome_directions(directions)
        return np.mean([self.light_fraction(points, Light.distant(d), radius, tangent, 1, turn=k * 0.6180339887498949)
                        for k, d in enumerate(dirs)], axis=0)

    def control_point_fraction(self, hair, light: Light | None, samples: int = DEFAULT_SAMPLES) -> np.ndarray:
        """(N,) the light fraction at each of a prim's control points (control_point_params: on the curve
        at the point's parameter), towards ``light``, or over the dome where ``light`` is None."""
        curve, u = control_point_params(hair)
        pos, tangent, radius = evaluate_world(hair, curve, u)
        if light is None:
            return self.dome_fraction(pos, radius, tangent)
        return self.light_fraction(pos, light, radius, tangent, samples)


def _cylinder_exit(x: np.ndarray, L: np.ndarray, T: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(n, k) how far along L each start x (offsets from the axis point, (n, k, 3)) leaves the cylinder of
    radius r around the axis T: the positive root of |P(x + h L)| = r (P: projection across T), 0 where
    the light runs along the fibre (the tube's inside does not block: see the module docstring), and
    at most 64 r."""
    PL = L - (L * T).sum(axis=1, keepdims=True) * T  # (n, 3)
    Px = x - (x * T[:, None]).sum(axis=2, keepdims=True) * T[:, None]  # (n, k, 3)
    a = (PL * PL).sum(axis=1)[:, None]
    b = (Px * PL[:, None]).sum(axis=2)
    R = r[:, None] * (1.0 + 1e-3)
    c = (Px * Px).sum(axis=2) - R * R
    disc = np.maximum(b * b - a * c, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.where(a > 1e-12, (-b + np.sqrt(disc)) / a, 0.0)
    return np.clip(np.nan_to_num(h, nan=0.0), 0.0, 64.0 * r[:, None])
