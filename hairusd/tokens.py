"""Every USD attribute, primvar and relationship name hairusd reads or writes, once."""

# HairAPI (schemas/schema.usda)
HAIR_API = "HairAPI"
HAIR_TYPE = "HairType"
HAIRTYPE = "primvars:hairtype"
HAIR_TYPES_REL = "hairusd:hairTypes"
SELF_SHADOW_NORMAL = "primvars:selfShadow:normal"
SELF_SHADOW_DEPTH = "primvars:selfShadow:depth"
# the spellings a DCC that cannot write ':' in names leaves behind (Blender 5 renames a:b to a_b)
SELF_SHADOW_NORMAL_ALT = ("primvars:selfShadow_normal",)
SELF_SHADOW_DEPTH_ALT = ("primvars:selfShadow_depth",)
SELF_SHADOW_SCALE = "hairusd:selfShadow:scale"
BAKE_RESOLUTION = "hairusd:bake:resolution"
BAKE_VOXEL_SIZE = "hairusd:bake:voxelSize"
BAKE_DIRECTIONS = "hairusd:bake:directions"
BAKE_TIME = "hairusd:bake:time"
BAKE_VERSION = "hairusd:bake:version"

# HairType
HT_COLOR = "hairusd:color"
HT_COLOR_MAPS = "hairusd:colorMaps"
HT_OPACITY = "hairusd:opacity"
HT_OPACITY_MAPS = "hairusd:opacityMaps"
HT_DIFFUSE = "hairusd:diffuse"
HT_SPECULAR = "hairusd:specular"
HT_SPECULAR_EXPONENT = "hairusd:specularExponent"
HT_SPECULAR_COLOR = "hairusd:specularColor"
HT_SHADOW_DENSITY = "hairusd:shadowDensity"
HT_WIDTH_SCALE = "hairusd:widthScale"
HT_CULL_FADE_ANGLE = "hairusd:cullFadeAngle"
HT_CULL_ANGLE = "hairusd:cullAngle"
# HairType's fibre model (the default shading; fallbacks: a default-constructed _core.FiberParams)
HT_FIBER_ABSORPTION = "hairusd:fiber:absorption"  # token: color, melanin or sigmaA
HT_FIBER_MELANIN = "hairusd:fiber:melanin"
HT_FIBER_MELANIN_REDNESS = "hairusd:fiber:melaninRedness"
HT_FIBER_TINT = "hairusd:fiber:tint"
HT_FIBER_SIGMA_A = "hairusd:fiber:sigmaA"
HT_FIBER_ROUGHNESS = "hairusd:fiber:roughness"
HT_FIBER_RADIAL_ROUGHNESS = "hairusd:fiber:radialRoughness"
HT_FIBER_CUTICLE_TILT = "hairusd:fiber:cuticleTilt"
HT_FIBER_IOR = "hairusd:fiber:ior"

# HairLobesAPI (schemas/schema.usda): the artist controls of a HairType, per lobe and for glints
HAIR_LOBES_API = "HairLobesAPI"
LOBES = ("R", "TT", "TRT")
LOBE_CONTROLS = ("color", "colorMap", "intensity", "shift", "width")


def lobe_attribute(lobe: str, control: str) -> str:
    """hairusd:lobe:<lobe>:<control>, e.g. hairusd:lobe:TRT:shift."""
    return f"hairusd:lobe:{lobe}:{control}"


GLINT_INTENSITY = "hairusd:glint:intensity"
GLINT_WIDTH = "hairusd:glint:width"
GLINT_VARIATION = "hairusd:glint:variation"

# UsdGeom
WIDTHS = "widths"
PRIMVARS_WIDTHS = "primvars:widths"
NORMALS = "normals"
PRIMVARS_NORMALS = "primvars:normals"
DISPLAY_COLOR = "primvars:displayColor"
DISPLAY_OPACITY = "primvars:displayOpacity"

# root uv: the standard name first, then what DCCs write (reference/usd_curves.md)
ROOT_UV = (
    "primvars:st",
    "primvars:surface_uv_coordinate",  # Blender
    "primvars:uv",  # Maya through Arnold (texCoord3f)
    "primvars:skinprimuv",  # Houdini (float3)
    "primvars:groom_root_uv",  # Unreal
)
