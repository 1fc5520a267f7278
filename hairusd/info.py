"""`hairusd info`: what a stage holds, as hairusd reads it (after validation)."""
from __future__ import annotations

import json

import numpy as np

from hairusd.prims import HairPrim
from hairusd.scene.materials import ABSORPTION_NAMES, FIBER_FIELDS
from hairusd.scene.pipeline import build_scene
from hairusd.scene.validate import DEFAULT_WIDTH_NAME


def _hair_summary(hair: HairPrim) -> dict:
    widths = None
    if hair.widths is not None and hair.widths.values.size:
        wv = hair.widths.values[np.isfinite(hair.widths.values)]
        widths = {
            "interpolation": hair.widths.interpolation,
            "inferred": not hair.widths.interpolation_authored,
            "min": float(wv.min()) if wv.size else None,
            "max": float(wv.max()) if wv.size else None,
            "source": hair.widths.name,
            "default": hair.widths.name == DEFAULT_WIDTH_NAME,  # none authored: drawn this wide
        }
    return {
        "path": hair.path,
        "curves": hair.curve_count,
        "points": hair.point_count,
        "type": hair.curve_type,
        "basis": hair.basis,
        "wrap": hair.wrap,
        "widths": widths,
        "normals": hair.normals.interpolation if hair.normals is not None else None,
        "primvars": hair.primvar_names,
        "root_uv": hair.root_uv_name if hair.root_uv is not None else None,
        "hair_api": hair.has_hair_api,
        "baked": hair.baked,
        "self_shadow_scale": hair.self_shadow_scale,
        "hairtypes": [ht.path if ht else None for ht in hair.hair_types],
        "hairtype_controls": {ht.path: ht.controls.changed() for ht in hair.hair_types
                              if ht and ht.controls is not None and not ht.controls.is_physical()},
        "nonfinite_points": hair.nonfinite_points,
        "instance": hair.instance,
        "material": _material_summary(hair),
    }


def _material_summary(hair: HairPrim) -> dict | None:
    """The bound material (scene.materials) and what was understood of it, None where none is bound."""
    m = hair.material
    if m is None:
        return None
    out = {"path": m.material, "shader": m.shader or None, "shader_id": m.shader_id or None,
           "understood": m.is_understood, "reads": list(m.understood)}
    if m.is_understood:
        out["lobe_controls"] = m.lobes.changed()
        params = {f: getattr(m, f) for f in FIBER_FIELDS}
        params["absorption"] = ABSORPTION_NAMES[m.absorption]
        out["fiber"] = {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}
        out["color_varies"] = {"per_curve": m.curve_color.shape[0] > 1, "along_strand": m.curve_color.shape[1] > 1}
    return out


def _animation(stage) -> dict:
    """The stage's time range and the prims that change over it: BasisCurves and meshes whose
    attributes hold more than one time sample, or whose transform may vary in time."""
    from pxr import UsdGeom

    time_range = ([stage.GetStartTimeCode(), stage.GetEndTimeCode(), stage.GetTimeCodesPerSecond()]
                  if stage.HasAuthoredTimeCodeRange() else None)
    animated = []
    for prim in stage.Traverse():
        if not (prim.IsA(UsdGeom.BasisCurves) or prim.IsA(UsdGeom.Mesh)):
            continue
        names = sorted(a.GetName() for a in prim.GetAttributes() if a.GetNumTimeSamples() > 1)
        moving = UsdGeom.Xformable(prim).TransformMightBeTimeVarying() or any(
            UsdGeom.Xformable(p).TransformMightBeTimeVarying() for p in _ancestors(prim) if p.IsA(UsdGeom.Xformable))
        if names or moving:
            animated.append({"path": str(prim.GetPath()), "attributes": names, "transform": bool(moving)})
    return {"time_range": time_range, "animated": animated}


def _ancestors(prim):
    parent = prim.GetParent()
    while parent and not parent.IsPseudoRoot():
        yield parent
        parent = parent.GetParent()


def collect_info(stage_path, time=None, diagnostics=None) -> dict:
    scene = build_scene(stage_path, time=time, diagnostics=diagnostics)
    hair = [_hair_summary(h) for h in scene.hair_prims()]
    return {
        "stage": scene.stage_path,
        "meters_per_unit": scene.meters_per_unit,
        "up_axis": scene.up_axis,
        "time": None if scene.time.IsDefault() else scene.time.GetValue(),
        "hair": hair,
        "totals": {"prims": len(hair), "curves": sum(h["curves"] for h in hair),
                   "points": sum(h["points"] for h in hair)},
        "not_rendered": [{"path": p, "purpose": purpose, "curves": n} for p, purpose, n in scene.unrendered_curves()],
        **_animation(scene.stage),
        "meshes": [{"path": m.path, "triangles": int(len(m.triangles)), "closed": m.closed}
                   for m in scene.meshes()],
        "cameras": [{"path": c.path, "projection": c.projection, "focal_length": c.focal_length,
                     "horizontal_aperture": c.horizontal_aperture, "vertical_aperture": c.vertical_aperture,
                     "clipping_range": list(c.clipping_range)} for c in scene.cameras()],
        "lights": [{"path": li.path, "kind": li.kind, "intensity": li.intensity, "exposure": li.exposure,
                    "color": list(li.color)} for li in scene.lights()],
        "render_settings": [{"path": r.path, "default": r.is_stage_default, "camera": r.camera,
                             "resolution": list(r.resolution),
                             "products": [p.product_name for p in r.products]}
                            for r in scene.render_settings()],
        "warnings": list(scene.diagnostics.lines),
        "notes": list(scene.diagnostics.notes),
    }


def format_info(info: dict) -> str:
    out = [f"stage {info['stage']}  (metersPerUnit {info['meters_per_unit']:g}, upAxis {info['up_axis']}"
           + (f", time {info['time']:g})" if info["time"] is not None else ")")]
    t = info["totals"]
    out.append(f"hair: {t['prims']} prims, {t['curves']} curves, {t['points']} points")
    tr = info["time_range"]
    out.append(f"time: frames {tr[0]:g}..{tr[1]:g} at {tr[2]:g} per second" if tr else "time: no time range")
    if info["animated"]:
        for a in info["animated"]:
            what = ", ".join(a["attributes"] + (["transform"] if a["transform"] else []))
            out.append(f"  animated: {a['path']} ({what})")
    elif tr:
        out.append("  nothing animated: every frame is the same")
    for skipped in info["not_rendered"]:
        out.append(f"  not rendered: {skipped['path']}: {skipped['curves']} curves of purpose {skipped['purpose']} "
                   "(only default and render purposes are drawn and baked)")
    for h in info["hair"]:
        w = h["widths"]
        wtxt = ("no widths" if not w or w["min"] is None else
                f"no widths (drawn {w['min']:.4g} wide)" if w.get("default") else
                f"widths {w['interpolation']}{' (inferred)' if w['inferred'] else ''} {w['min']:.4g}..{w['max']:.4g}")
        flags = [x for x, on in (("HairAPI", h["hair_api"]), ("baked", h["baked"])) if on]
        out.append(f"  {h['path']}: {h['curves']} curves, {h['points']} points, {h['type']} {h['basis']} "
                   f"{h['wrap']}, {wtxt}" + (f" [{', '.join(flags)}]" if flags else ""))
        if h["primvars"]:
            out.append(f"    primvars: {', '.join(h['primvars'])}")
        if h["hairtypes"]:
            out.append(f"    hairtypes: {', '.join(p or '(missing)' for p in h['hairtypes'])}")
        for path, changed in h["hairtype_controls"].items():
            out.append(f"    hairtype {path}: artist controls {', '.join(changed)} "
                       "(applied by the fibre shading; --shading kajiya-kay ignores them)")
        if h["material"]:
            out.append(_material_line(h["material"]))
    for m in info["meshes"]:
        out.append(f"mesh {m['path']}: {m['triangles']} triangles{' (closed)' if m['closed'] else ''}")
    for c in info["cameras"]:
        out.append(f"camera {c['path']}: {c['projection']}, focal {c['focal_length']:g}, "
                   f"aperture {c['horizontal_aperture']:g}x{c['vertical_aperture']:g}")
    for li in info["lights"]:
        out.append(f"light {li['path']}: {li['kind']}, intensity {li['intensity']:g}, exposure {li['exposure']:g}")
    for r in info["render_settings"]:
        out.append(f"render settings {r['path']}{' (stage default)' if r['default'] else ''}: "
                   f"{r['resolution'][0]}x{r['resolution'][1]}, camera {r['camera']}, "
                   f"products {', '.join(r['products']) or '-'}")
    if info["warnings"]:
        out.append(f"{len(info['warnings'])} warning(s) (printed above)")
    return "\n".join(out)


def _material_line(m: dict) -> str:
    shader = f"{m['shader']} ({m['shader_id']})" if m["shader"] else "no surface shader"
    if not m["understood"]:
        why = f": {'; '.join(m['reads'])}" if m["reads"] else ""
        return f"    material {m['path']}: {shader} not understood{why} (hairtype shading)"
    f = m["fiber"]
    source = {"melanin": f"melanin {f['melanin']:.3g}, redness {f['melanin_redness']:.3g}",
              "color": "colour (" + ", ".join(f"{c:.3g}" for c in f["color"]) + ")",
              "sigma_a": "sigma_a (" + ", ".join(f"{c:.3g}" for c in f["sigma_a"]) + ")"}[f["absorption"]]
    return f"    material {m['path']}: {shader}; fibre absorption from {source}; read: {'; '.join(m['reads'])}"


def info_json(info: dict) -> str:
    return json.dumps(info, indent=2)
