#!/usr/bin/env python3
"""The Blender side of hairusd's round-trip tests: run with the bpy venv's Python (tools/blender_env.py).

It imports nothing from hairusd and nothing from pxr (bpy has no pxr module): it talks to hairusd
only through USD files. What Blender holds after an import, or what it created before an export,
is written as a *dump*: a small hand-written .usda with one Scope per Curves object holding its
world matrix, curve offsets and every attribute (name, domain, data type, flattened values), so
the hairusd side can compare Blender's own data model with the stage, not just Blender's
re-export.

    python tools/blender_roundtrip.py import IN.usd DUMP.usda [--export OUT.usda]
        Import IN into an empty scene (Blender's USD importer, default options), dump every
        Curves object, and optionally export the scene again with Blender's USD exporter.

    python tools/blender_roundtrip.py make-hair OUT.usda DUMP.usda [--curves N] [--seed S]
        Create a hair Curves object with custom attributes (per point: stiffness, groom:weight,
        rest_dir; per curve: clump_id, surface_uv_coordinate, tint), under a transformed object,
        dump it, and export the scene with Blender's USD exporter (default options).
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

import bpy

# Blender attribute data type -> (foreach_get key, components, USD dump type)
_TYPES = {
    "FLOAT": ("value", 1, "float"),
    "INT": ("value", 1, "int"),
    "INT8": ("value", 1, "int"),
    "BOOLEAN": ("value", 1, "int"),
    "FLOAT_VECTOR": ("vector", 3, "float"),
    "FLOAT2": ("vector", 2, "float"),
    "INT32_2D": ("value", 2, "int"),
    "FLOAT_COLOR": ("color", 4, "float"),
    "BYTE_COLOR": ("color", 4, "float"),
    "QUATERNION": ("value", 4, "float"),
}


def _usd_string(text: str) -> str:
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _numbers(values: np.ndarray, kind: str) -> str:
    if kind == "int":
        return ", ".join(str(int(v)) for v in values.tolist())
    return ", ".join("%.9g" % v for v in values.astype(np.float64).tolist())


def _attribute_values(attr, n: int) -> tuple[np.ndarray, int, str] | None:
    entry = _TYPES.get(attr.data_type)
    if entry is None:
        return None
    key, comps, kind = entry
    if attr.data_type == "BOOLEAN":
        buf = np.zeros(n, bool)
    else:
        buf = np.zeros(n * comps, np.int32 if kind == "int" else np.float32)
    attr.data.foreach_get(key, buf)
    return buf.astype(np.int64 if kind == "int" else np.float32), comps, kind


def dump(path: str, command: str, source: str) -> int:
    """Write what Blender holds for every Curves object; returns how many there were."""
    lines = ["#usda 1.0", "(", "    customLayerData = {",
             f"        string blender = {_usd_string(bpy.app.version_string)}",
             f"        string command = {_usd_string(command)}",
             "        string generator = \"tools/blender_roundtrip.py\"",
             f"        string source = {_usd_string(source)}",
             "    }", ")", "", 'def Scope "Objects"', "{"]
    objects = sorted((o for o in bpy.data.objects if o.type == "CURVES"), key=lambda o: o.name)
    for i, ob in enumerate(objects):
        c = ob.data
        offsets = np.zeros(len(c.curves) + 1, np.int32)
        c.curve_offset_data.foreach_get("value", offsets)
        m = ob.matrix_world
        rows = ", ".join("(" + ", ".join("%.17g" % m[r][k] for k in range(4)) + ")" for r in range(4))
        lines += [f'    def Scope "o{i}" (', "        customData = {",
                  f"            string name = {_usd_string(ob.name)}",
                  f"            string parent = {_usd_string(ob.parent.name if ob.parent else '')}",
                  "        }", "    )", "    {",
                  f"        custom matrix4d matrixWorld = ({rows})",
                  f"        custom int[] curveOffsets = [{_numbers(offsets, 'int')}]"]
        for j, attr in enumerate(sorted(c.attributes, key=lambda a: a.name)):
            n = len(c.points) if attr.domain == "POINT" else len(c.curves) if attr.domain == "CURVE" else len(attr.data)
            got = _attribute_values(attr, n)
            if got is None:
                continue
            values, comps, kind = got
            lines += [f'        def Scope "a{j}"', "        {",
                      f"            custom string name = {_usd_string(attr.name)}",
                      f"            custom token domain = {_usd_string(attr.domain)}",
                      f"            custom token dataType = {_usd_string(attr.data_type)}",
                      f"            custom int components = {comps}",
                      f"            custom {kind}[] values = [{_numbers(values, kind)}]", "        }"]
        lines.append("    }")
    lines.append("}")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
    return len(objects)


def cmd_import(args) -> int:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.wm.usd_import(filepath=args.input)
    if "FINISHED" not in result:
        print(f"blender_roundtrip: import of {args.input} failed: {result}", file=sys.stderr)
        return 1
    n = dump(args.dump, "import", args.input)
    print(f"blender_roundtrip: {n} Curves object(s) from {args.input}", file=sys.stderr)
    if args.export:
        result = bpy.ops.wm.usd_export(filepath=args.export)
        if "FINISHED" not in result:
            print(f"blender_roundtrip: export to {args.export} failed: {result}", file=sys.stderr)
            return 1
    return 0


def make_hair(n_curves: int, seed: int):
    """A small groom on a disc: variable points per curve, custom attributes on both domains."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(4, 10, n_curves)
    total = int(counts.sum())
    curves = bpy.data.hair_curves.new("Fur")
    curves.add_curves(counts.tolist())
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    k = np.arange(total) - np.repeat(starts, counts)  # index along the strand
    t = k / np.repeat(counts - 1, counts)
    ang = rng.uniform(0, 2 * math.pi, n_curves)
    rad = 0.3 * np.sqrt(rng.uniform(0, 1, n_curves))
    roots = np.stack([rad * np.cos(ang), rad * np.sin(ang), np.zeros(n_curves)], axis=1)
    length = rng.uniform(0.2, 0.4, n_curves)
    lean = rng.normal(0.0, 0.25, (n_curves, 2))
    pos = np.repeat(roots, counts, axis=0)
    pos[:, 2] += np.repeat(length, counts) * t
    pos[:, :2] += np.repeat(lean * length[:, None], counts, axis=0) * (t ** 2)[:, None]
    pos[:, 0] += 0.01 * np.sin(7.0 * t + np.repeat(ang, counts))
    curves.attributes["position"].data.foreach_set("vector", pos.astype(np.float32).ravel())

    def new(name, kind, domain, values):
        attr = curves.attributes.get(name) or curves.attributes.new(name, kind, domain)
        key = _TYPES[kind][0]
        attr.data.foreach_set(key, np.ascontiguousarray(values).ravel())

    new("radius", "FLOAT", "POINT", (0.004 * (1.0 - 0.7 * t)).astype(np.float32))
    new("stiffness", "FLOAT", "POINT", (1.0 - t).astype(np.float32))
    new("groom:weight", "FLOAT", "POINT", (0.5 + 0.5 * np.cos(3 * t)).astype(np.float32))
    new("rest_dir", "FLOAT_VECTOR", "POINT", np.tile(np.float32([0, 0, 1]), (total, 1)))
    new("clump_id", "INT", "CURVE", (np.arange(n_curves) % 5).astype(np.int32))
    uv = np.stack([(roots[:, 0] + 0.3) / 0.6, (roots[:, 1] + 0.3) / 0.6], axis=1).astype(np.float32)
    new("surface_uv_coordinate", "FLOAT2", "CURVE", uv)
    tint = np.concatenate([rng.uniform(0.2, 0.9, (n_curves, 3)), np.ones((n_curves, 1))], axis=1)
    new("tint", "FLOAT_COLOR", "CURVE", tint.astype(np.float32))
    ob = bpy.data.objects.new("Fur", curves)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = (0.5, -0.25, 1.0)
    ob.rotation_euler = (0.3, 0.0, 0.6)
    ob.scale = (2.0, 2.0, 2.0)
    bpy.context.view_layer.update()
    return ob


def cmd_make_hair(args) -> int:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    make_hair(args.curves, args.seed)
    dump(args.dump, "make-hair", "")
    result = bpy.ops.wm.usd_export(filepath=args.output)
    if "FINISHED" not in result:
        print(f"blender_roundtrip: export to {args.output} failed: {result}", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="blender_roundtrip.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("import")
    p.add_argument("input")
    p.add_argument("dump")
    p.add_argument("--export")
    p.set_defaults(run=cmd_import)
    p = sub.add_parser("make-hair")
    p.add_argument("output")
    p.add_argument("dump")
    p.add_argument("--curves", type=int, default=40)
    p.add_argument("--seed", type=int, default=5)
    p.set_defaults(run=cmd_make_hair)
    args = parser.parse_args(argv)
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
