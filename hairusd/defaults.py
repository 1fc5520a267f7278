"""Defaults, defined once: what hairusd uses where a stage authors nothing.

Read by the stage reader (HairType attributes without a value), the delegate (the shading of hair
without a hairtype), the scene filters (cull angles and width scale of such hair), the preview and
``hairusd validate``. The hairusd schema's fallbacks (``schemas/schema.usda``: HairType's colour,
opacity, shading and cull angles; HairAPI's self-shadow scale and its primvars' interpolation) come
from USD's schema registry; where the registry does not know the schema (it was built before
``import hairusd``, and ``hairusd.schema`` has warned), from the generated schema layer the plugin
registers, the same file. One default is no schema attribute: the colour of hair that has neither a
hairtype nor a displayColor (``PLAIN_HAIR_COLOR``). HairType's fibre-model attributes have no schema
fallback: theirs are a default-constructed ``_core.FiberParams`` (``FIBER_DEFAULTS``), defined in the
core (shading/fiber_params.hpp).
"""
from __future__ import annotations

from pxr import Sdf, Usd

from hairusd import _core, tokens
from hairusd.prims import HairType
from hairusd.schema import SCHEMA_DIR, register_schema

# The colour of hair with neither a hairtype nor a displayColor (UsdGeom gives displayColor no
# fallback). It is not HairType's colour fallback, which is what a HairType prim without a colour
# gets: the two differ, and each is what that case renders.
PLAIN_HAIR_COLOR = (0.45, 0.32, 0.22)


# HairType record field (hairusd.prims.HairType) -> HairType attribute, every attribute with a fallback
HAIR_TYPE_ATTRIBUTES = {
    "color": tokens.HT_COLOR, "opacity": tokens.HT_OPACITY, "diffuse": tokens.HT_DIFFUSE,
    "specular": tokens.HT_SPECULAR, "specular_exponent": tokens.HT_SPECULAR_EXPONENT,
    "specular_color": tokens.HT_SPECULAR_COLOR, "shadow_density": tokens.HT_SHADOW_DENSITY,
    "width_scale": tokens.HT_WIDTH_SCALE, "cull_fade_angle": tokens.HT_CULL_FADE_ANGLE,
    "cull_angle": tokens.HT_CULL_ANGLE,
}


# HairType fibre-model attribute -> its _core.FiberParams field (absorption: a token, see
# FIBER_ABSORPTION); unauthored ones take FIBER_DEFAULTS' value
FIBER_ATTRIBUTES = {
    "absorption": tokens.HT_FIBER_ABSORPTION, "melanin": tokens.HT_FIBER_MELANIN,
    "melanin_redness": tokens.HT_FIBER_MELANIN_REDNESS, "tint": tokens.HT_FIBER_TINT,
    "sigma_a": tokens.HT_FIBER_SIGMA_A, "roughness": tokens.HT_FIBER_ROUGHNESS,
    "radial_roughness": tokens.HT_FIBER_RADIAL_ROUGHNESS, "alpha": tokens.HT_FIBER_CUTICLE_TILT,
    "eta": tokens.HT_FIBER_IOR,
}
# hairusd:fiber:absorption's tokens -> the core's absorption source
FIBER_ABSORPTION = {"color": _core.FiberAbsorption.COLOR, "melanin": _core.FiberAbsorption.MELANIN,
                    "sigmaA": _core.FiberAbsorption.SIGMA_A}
# the fibre parameters' fallbacks (read-only use: fiber_params copies them)
FIBER_DEFAULTS = _core.FiberParams()


class _SchemaFallbacks:
    """Attribute fallbacks and metadata of one schema class: the registry's prim definition, else the
    class's prim spec in the generated schema layer."""

    def __init__(self, schema_name: str, definition):
        self.schema_name = schema_name
        self.definition = definition
        self.layer = self.spec = None
        if definition is None:  # (the layer is held: its specs expire with it)
            self.layer = Sdf.Layer.FindOrOpen(str(SCHEMA_DIR / "generatedSchema.usda"))
            self.spec = self.layer.GetPrimAtPath(f"/{schema_name}") if self.layer else None
            if self.spec is None:
                raise RuntimeError(f"hairusd: the {schema_name} schema is neither registered nor in "
                                   f"{SCHEMA_DIR / 'generatedSchema.usda'}: the installation is incomplete")

    def _attribute_spec(self, name: str):
        spec = self.spec.attributes.get(name) if self.spec is not None else None
        if spec is None and self.definition is None:
            raise KeyError(f"{self.schema_name} has no attribute {name}")
        return spec

    def value(self, name: str):
        if self.definition is not None:
            value = self.definition.GetAttributeFallbackValue(name)
        else:
            value = self._attribute_spec(name).default
        if value is None:
            raise KeyError(f"{self.schema_name}.{name} has no fallback in the schema")
        return value

    def metadata(self, name: str, key: str):
        if self.definition is not None:
            return self.definition.GetPropertyMetadata(name, key)
        return self._attribute_spec(name).GetInfo(key)


def _schema(schema_name: str, applied_api: bool) -> _SchemaFallbacks:
    register_schema()
    registry = Usd.SchemaRegistry()
    find = registry.FindAppliedAPIPrimDefinition if applied_api else registry.FindConcretePrimDefinition
    return _SchemaFallbacks(schema_name, find(schema_name))


def _hair_type_defaults() -> HairType:
    schema = _schema(tokens.HAIR_TYPE, applied_api=False)
    values = {field: schema.value(name) for field, name in HAIR_TYPE_ATTRIBUTES.items()}
    record = HairType.from_values("", values, lambda n: [""] * n, lambda n: [""] * n)
    record.color.setflags(write=False)  # shared by every caller
    record.opacity.setflags(write=False)
    return record


# HairType's fallbacks as a HairType record (no prim: path ""), what a hairtype without the attribute
# gets and what curves without a hairtype shade with
HAIR_TYPE = _hair_type_defaults()

_hair_api = _schema(tokens.HAIR_API, applied_api=True)
# where the fallbacks were read: "registry", or "generatedSchema.usda" where the registry lacks the schema
FALLBACKS_FROM = "registry" if _hair_api.definition is not None else "generatedSchema.usda"
# the optical depth a normalised self-shadow depth of 1 stands for, where a bake authors none
SELF_SHADOW_SCALE = float(_hair_api.value(tokens.SELF_SHADOW_SCALE))
# HairLobesAPI's fallbacks (the artist controls of a HairType: hairusd.lobes), the physical model's
HAIR_LOBES = _schema(tokens.HAIR_LOBES_API, applied_api=True)
# HairAPI's primvars and the interpolation the schema gives them
HAIR_API_INTERPOLATION = {name: str(_hair_api.metadata(name, "interpolation"))
                          for name in (tokens.HAIRTYPE, tokens.SELF_SHADOW_NORMAL, tokens.SELF_SHADOW_DEPTH)}


# displayColor and HairType colours are albedos: beyond this a value is not a colour but a broken one
# (1e38 overflows the shading); such values are clamped with a warning
MAX_DISPLAY_COLOR = 1000.0
