#!/usr/bin/env python3
"""Measure hairusd's fibre model (hairusd._core.FiberModel) against Cycles' Principled Hair BSDF
(Chiang model) in the far field: single straight fibres, one sun, direct light only.

A grid of G x G short thick fibres, each with its own tangent, is rendered by Cycles through bpy
(the venv of tools/blender_env.py) under one sun of irradiance 1 and an orthographic camera, with
the film transparent, no bounces (the fibre's internal paths are in the BSDF), no shadows
between fibres and a one-pixel box filter (so that each pixel's samples cover its area: a narrow
filter samples one h per pixel). The world's default grey is switched off. The mean radiance over each fibre's projected area (RGB summed over the pixels of
the fibre's middle, divided by their summed alpha) is the BSDF averaged over the offset h, Cycles'
S(tangent, light, eye); hairusd's FiberModel.evaluate gives the same quantity from its tables.

    python tools/fiber_vs_cycles.py [--grid 4] [--spp 256] [--hairtype brown|blond|black|all]
                                    [--alpha DEG] [--seed S] [--json OUT.json]

Prints, per hairtype, the per-fibre ratio hairusd / Cycles and its spread, and also the ratio for
the opposite tilt (-alpha), which says whether the cuticle tilt points the same way in both. About
7 s per hairtype at the defaults on one core (Cycles on the CPU, one thread). Fibres along a
world axis are avoided (random tangents): Cycles rendered an axis-aligned fibre up to 2.6x off.

The Blender side (run by this script as `BPY_PYTHON fiber_vs_cycles.py --blender JOB.json OUT.json`)
imports nothing from hairusd.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HAIRTYPES = {  # Cycles' melanin parametrisation; hairusd's FiberParams take the same numbers
    "brown": dict(melanin=0.8, melanin_redness=1.0),
    "blond": dict(melanin=0.2, melanin_redness=0.4),
    "black": dict(melanin=0.97, melanin_redness=0.1),
}
TILE = 1.5       # world units per fibre's cell
LENGTH = 1.0     # fibre length
RADIUS = 0.04    # fibre radius
TILE_PX = 96     # pixels per cell
MIDDLE = 0.3     # pixels within +-MIDDLE x length of the fibre's centre, along its axis, are averaged


def frame(z):
    """An orthonormal (x, y, z) with the given z (unit)."""
    z = np.asarray(z, float) / np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    return x, np.cross(z, x), z


def pick_directions(grid: int, seed: int):
    """One light and eye direction for the scene and a tangent per fibre, none near the view axis."""
    rng = np.random.default_rng(seed)
    eye = np.array([0.0, -1.0, 0.25])
    eye /= np.linalg.norm(eye)
    light = rng.normal(size=3)
    light /= np.linalg.norm(light)
    tangents = []
    while len(tangents) < grid * grid:
        t = rng.normal(size=3)
        t /= np.linalg.norm(t)
        if abs(t @ eye) < 0.85:  # the fibre must show its length to the camera
            tangents.append(t)
    return light, eye, np.array(tangents)


def cell_centres(grid: int, eye):
    """World-space centres of the fibres: the cells of a grid in the camera's image plane."""
    cx, cy, _ = frame(eye)
    offs = (np.arange(grid) - (grid - 1) / 2) * TILE
    return np.array([u * cx + v * cy for v in offs[::-1] for u in offs])


# ----------------------------------------------------------------------------- Blender side

def blender_main(job_path: str, out_path: str) -> int:
    import bpy
    from mathutils import Matrix, Vector

    job = json.loads(Path(job_path).read_text())
    grid, eye, light = job["grid"], np.array(job["eye"]), np.array(job["light"])
    tangents, centres = np.array(job["tangents"]), np.array(job["centres"])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = job["spp"]
    scene.cycles.use_denoising = False
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.max_bounces = 0  # direct light only: the far-field BSDF holds the fibre's inner paths
    scene.cycles.pixel_filter_type = "BOX"  # samples spread evenly over each pixel: over h across the fibre
    scene.cycles.filter_width = 1.0
    scene.cycles.seed = 1
    scene.cycles_curves.shape = "THICK"
    scene.render.film_transparent = True
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 1
    scene.render.resolution_x = scene.render.resolution_y = grid * TILE_PX
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.view_settings.view_transform = "Standard"
    scene.world = bpy.data.worlds.new("black")  # a new world's nodes light the scene 0.05 grey
    scene.world.use_nodes = True
    for node in scene.world.node_tree.nodes:
        if node.type == "BACKGROUND":
            node.inputs["Strength"].default_value = 0.0

    cam_data = bpy.data.cameras.new("cam")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = grid * TILE
    cam = bpy.data.objects.new("cam", cam_data)
    cx, cy, cz = frame(eye)
    rot = Matrix([list(cx), list(cy), list(cz)]).transposed()
    cam.matrix_world = Matrix.Translation(Vector(list(10.0 * eye))) @ rot.to_4x4()
    scene.collection.objects.link(cam)
    scene.camera = cam

    sun_data = bpy.data.lights.new("sun", "SUN")
    sun_data.energy = 1.0  # irradiance, W/m^2, normal to the light's direction
    sun_data.angle = 0.0
    sun = bpy.data.objects.new("sun", sun_data)
    lx, ly, lz = frame(light)  # the sun shines along its -Z: +Z towards the light
    sun.matrix_world = Matrix([list(lx), list(ly), list(lz)]).transposed().to_4x4()
    scene.collection.objects.link(sun)

    from cycles_hair import principled_hair_material  # tools/, this script's folder

    mat = principled_hair_material(bpy, job["params"])

    for k, (t, c) in enumerate(zip(tangents, centres)):
        curves = bpy.data.hair_curves.new(f"fibre{k}")
        curves.add_curves([4])
        for j in range(4):  # collinear: straight for any basis
            pt = curves.points[j]
            pt.position = tuple(c + (j / 3 - 0.5) * LENGTH * t)
            pt.radius = RADIUS
        curves.materials.append(mat)
        obj = bpy.data.objects.new(f"fibre{k}", curves)
        obj.visible_shadow = False  # no fibre shadows another
        scene.collection.objects.link(obj)

    with tempfile.TemporaryDirectory() as tmp:
        scene.render.filepath = os.path.join(tmp, "fibres.exr")
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(scene.render.filepath)
        w, h = img.size
        px = np.array(img.pixels[:], dtype=np.float64).reshape(h, w, 4)[::-1]  # top row first
    result = []
    size = grid * TILE_PX
    for k, (t, c) in enumerate(zip(tangents, centres)):
        # pixel centres in the camera plane (world units), relative to the fibre's centre
        u = (np.arange(size) + 0.5) / size * grid * TILE - grid * TILE / 2
        xx, yy = np.meshgrid(u, -u)
        rel_x, rel_y = xx - c @ cx, yy - c @ cy
        axis = np.array([t @ cx, t @ cy])
        along = rel_x * axis[0] + rel_y * axis[1]  # distance along the projected axis x its length
        inside = (np.abs(along) <= MIDDLE * LENGTH * (axis @ axis)) & (np.abs(rel_x) < TILE / 2) & (np.abs(rel_y) < TILE / 2)
        alpha = px[..., 3][inside].sum()
        rgb = px[..., :3][inside].sum(0)
        result.append({"rgb": (rgb / max(alpha, 1e-12)).tolist(), "alpha_px": float(alpha)})
    Path(out_path).write_text(json.dumps(result))
    return 0


# ----------------------------------------------------------------------------- hairusd side

def bpy_python() -> str:
    here = Path(__file__).resolve().parent
    res = subprocess.run([sys.executable, str(here / "blender_env.py")], capture_output=True, text=True)
    if res.returncode != 0:
        sys.exit("fiber_vs_cycles: no bpy venv (python tools/blender_env.py says):\n" + res.stderr)
    return res.stdout.strip().splitlines()[-1]


def measure(name: str, params: dict, grid: int, spp: int, seed: int, python: str) -> dict:
    from hairusd import _core

    light, eye, tangents = pick_directions(grid, seed)
    centres = cell_centres(grid, eye)
    job = {"grid": grid, "spp": spp, "eye": eye.tolist(), "light": light.tolist(),
           "tangents": tangents.tolist(), "centres": centres.tolist(), "params": params}
    with tempfile.TemporaryDirectory() as tmp:
        job_path, out_path = os.path.join(tmp, "job.json"), os.path.join(tmp, "out.json")
        Path(job_path).write_text(json.dumps(job))
        res = subprocess.run([python, __file__, "--blender", job_path, out_path], capture_output=True, text=True)
        if res.returncode != 0:
            sys.exit(f"fiber_vs_cycles: Blender failed:\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}")
        cycles = np.array([r["rgb"] for r in json.loads(Path(out_path).read_text())])
    f32 = lambda a: np.asarray(a, np.float32)  # noqa: E731
    ours = {}
    for sign in (1, -1):
        fp = _core.FiberParams(melanin=params["melanin"], melanin_redness=params["melanin_redness"],
                               roughness=params["roughness"], radial_roughness=params["radial_roughness"],
                               alpha=sign * params["alpha"], eta=params["eta"])
        ours[sign] = _core.FiberModel(fp).evaluate(f32(tangents), f32(light), f32(eye))
    sin_i, sin_o = tangents @ light, tangents @ eye
    lum = np.array([0.2126, 0.7152, 0.0722])
    ratio = {s: (ours[s] @ lum) / np.maximum(cycles @ lum, 1e-9) for s in ours}
    return {"hairtype": name, "params": params, "spp": spp, "sin_theta_i": sin_i.tolist(),
            "sin_theta_o": sin_o.tolist(), "cycles": cycles.tolist(), "hairusd": ours[1].tolist(),
            "ratio_luminance": ratio[1].tolist(), "ratio_luminance_opposite_tilt": ratio[-1].tolist(),
            "ratio_rgb": (ours[1] / np.maximum(cycles, 1e-9)).tolist()}


def summarise(r: dict) -> str:
    rat, opp = np.array(r["ratio_luminance"]), np.array(r["ratio_luminance_opposite_tilt"])
    cyc, our = np.array(r["cycles"]), np.array(r["hairusd"])
    rel = np.abs(our - cyc).sum(1) / np.maximum(cyc.sum(1), 1e-9)
    lum = np.array([0.2126, 0.7152, 0.0722])
    bright = cyc @ lum >= 0.01 * (cyc @ lum).max()
    lines = [f"{r['hairtype']}: {len(rat)} fibres, {r['spp']} spp; hairusd / Cycles (luminance): "
             f"median {np.median(rat):.3f}, range {rat.min():.3f}..{rat.max():.3f} "
             f"({rat[bright].min():.3f}..{rat[bright].max():.3f} over the {bright.sum()} above 1% of the brightest), "
             f"summed over the fibres {(our @ lum).sum() / (cyc @ lum).sum():.3f}; "
             f"mean |RGB difference| / Cycles {rel.mean():.3f}; with the tilt reversed median {np.median(opp):.3f}, "
             f"range {opp.min():.3f}..{opp.max():.3f}",
             "   sin_i   sin_o   Cycles RGB                 hairusd RGB                ratio"]
    for k in range(len(rat)):
        lines.append(f"  {r['sin_theta_i'][k]:6.3f}  {r['sin_theta_o'][k]:6.3f}  "
                     + " ".join(f"{v:8.5f}" for v in cyc[k]) + "   " + " ".join(f"{v:8.5f}" for v in our[k])
                     + f"   {rat[k]:.3f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--blender", nargs=2, metavar=("JOB", "OUT"), help=argparse.SUPPRESS)
    ap.add_argument("--grid", type=int, default=4)
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--hairtype", choices=[*HAIRTYPES, "all"], default="all")
    ap.add_argument("--roughness", type=float, default=0.3)
    ap.add_argument("--radial-roughness", type=float, default=0.3)
    ap.add_argument("--alpha", type=float, default=2.0, help="cuticle tilt, degrees")
    ap.add_argument("--eta", type=float, default=1.55)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--json", help="write the measurements here")
    args = ap.parse_args(argv)
    if args.blender:
        return blender_main(*args.blender)
    python = bpy_python()
    names = list(HAIRTYPES) if args.hairtype == "all" else [args.hairtype]
    results = []
    for name in names:
        params = dict(HAIRTYPES[name], roughness=args.roughness, radial_roughness=args.radial_roughness,
                      alpha=args.alpha, eta=args.eta)
        r = measure(name, params, args.grid, args.spp, args.seed, python)
        print(summarise(r), flush=True)
        results.append(r)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
