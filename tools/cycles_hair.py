"""The Blender side's Principled Hair material (Cycles' Chiang model from Cycles' melanin parametrisation),
shared by tools/fiber_vs_cycles.py and tools/shading_vs_cycles.py. Imported only under bpy's Python (the
scripts' own folder is its sys.path[0]); imports nothing from hairusd."""
from __future__ import annotations

import math


def principled_hair_material(bpy, params: dict, name: str = "hair"):
    """A material whose surface is Principled Hair (CHIANG, MELANIN) with params' melanin,
    melanin_redness, roughness, radial_roughness, eta and alpha (cuticle tilt, degrees); no tint, coat
    or randomness, so that it is exactly hairusd's FiberParams."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    hair = nodes.new("ShaderNodeBsdfHairPrincipled")
    hair.model = "CHIANG"
    hair.parametrization = "MELANIN"
    hair.inputs["Melanin"].default_value = params["melanin"]
    hair.inputs["Melanin Redness"].default_value = params["melanin_redness"]
    hair.inputs["Tint"].default_value = (1.0, 1.0, 1.0, 1.0)
    hair.inputs["Roughness"].default_value = params["roughness"]
    hair.inputs["Radial Roughness"].default_value = params["radial_roughness"]
    hair.inputs["Coat"].default_value = 0.0
    hair.inputs["IOR"].default_value = params["eta"]
    hair.inputs["Offset"].default_value = math.radians(params["alpha"])
    hair.inputs["Random Color"].default_value = 0.0
    hair.inputs["Random Roughness"].default_value = 0.0
    out = nodes.new("ShaderNodeOutputMaterial")
    mat.node_tree.links.new(hair.outputs[0], out.inputs["Surface"])
    return mat
