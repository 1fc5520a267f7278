"""Hair materials as users author them (issue 16): each hair prim's bound material, read into the fibre
model's parameter record.

Sits after ``scene.validate`` in the scene filter chain (``scene.pipeline``): ``MaterialFilter`` resolves
the material USD binds to every hair prim (``UsdShade.MaterialBindingAPI.ComputeBoundMaterial`` with the
render purpose, ``full``, which falls back to the all-purpose binding: direct, inherited and
collection-based bindings as USD resolves them), follows its surface network and sets ``HairPrim.material``
to a ``HairMaterial``: the fields of ``_core.FiberParams`` (defaults from a default-constructed one) plus
the colour the fibre shows, per curve and root -> tip where the network makes it so (a ramp, user data,
a primvar reader). The delegate (``render.delegate.hairtype_tables``) draws that colour in place of the
hairtype and display colours; ``prim_fiber_params`` hands the record to the fibre shading.

Surface outputs are tried in the order of RENDER_CONTEXTS (``mtlx``, ``arnold``, the universal one): the
first one understood wins. What each shader and pattern node means for the record is in
``scene.shader_networks`` (MaterialX chiang_hair_bsdf and its helpers, Arnold standard_hair and
standard_surface with ramp_rgb / user_data nodes, UsdPreviewSurface). A material that is not understood
gets one note naming its shader, and the prim keeps its hairtype's shading; a broken network (a connection
to a prim that does not exist, a cycle) one warning naming the file and the shader prim.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pxr import Usd, UsdShade

from hairusd import _core
from hairusd.defaults import FIBER_DEFAULTS
from hairusd.errors import InputError
from hairusd.prims import HairPrim
from hairusd.lobes import ArtistControls
from hairusd.scene.shader_networks import BadNetwork, Network, NotUnderstood, as_rgb, base_id, surface

FIBER = FIBER_DEFAULTS  # the record's defaults (defined once, in the core)
RENDER_CONTEXTS = ("mtlx", "arnold", "")  # surface outputs tried in this order ("": universal)
ABSORPTION_NAMES = {_core.FiberAbsorption.MELANIN: "melanin", _core.FiberAbsorption.COLOR: "color",
                    _core.FiberAbsorption.SIGMA_A: "sigma_a"}


@dataclass
class HairMaterial:
    """A bound material as the fibre model's record: ``FiberParams``' fields by name, then where it came
    from and what was understood of it.

    ``curve_color`` (N, S, 3), N 1 or the prim's curve count, S 1 or ``shader_networks.STRAND_SAMPLES``
    (root -> tip): the
    colour the fibres show (for melanin and absorption, Chiang et al. 2016's colour of that absorption);
    None where the material was not understood. The scalar fields hold an input's mean where the network
    makes it vary per curve; ``curve_color`` holds its effect exactly.
    """

    absorption: _core.FiberAbsorption = FIBER.absorption
    melanin: float = FIBER.melanin
    melanin_redness: float = FIBER.melanin_redness
    tint: tuple = as_rgb(FIBER.tint)
    color: tuple = as_rgb(FIBER.color)
    sigma_a: tuple = as_rgb(FIBER.sigma_a)
    roughness: float = FIBER.roughness
    radial_roughness: float = FIBER.radial_roughness
    alpha: float = FIBER.alpha
    eta: float = FIBER.eta
    material: str = ""  # the Material prim
    shader: str = ""  # its surface shader prim
    shader_id: str = ""
    understood: list[str] = field(default_factory=list)  # what was read, in words (hairusd info)
    lobes: ArtistControls = field(default_factory=ArtistControls)  # per-lobe tints the shader carries
    curve_color: np.ndarray | None = None

    @property
    def is_understood(self) -> bool:
        return self.curve_color is not None

    def fiber_params(self) -> _core.FiberParams:
        """The record as the core's FiberParams."""
        return _core.FiberParams(**{f: getattr(self, f) for f in FIBER_FIELDS})

    def summary(self) -> str:
        """One line: the shader and what was understood of it."""
        if not self.is_understood:
            why = f" ({'; '.join(self.understood)})" if self.understood else ""
            return f"{self.shader or '(no surface)'} ({self.shader_id or '-'}): not understood{why}"
        return f"{self.shader} ({self.shader_id}): " + "; ".join(self.understood)


# _core.FiberParams' physical fields, in the record's order (the one list of them: the delegate builds
# records from it; the artist controls are its further field ``controls``, hairusd.lobes)
FIBER_FIELDS = ("absorption", "melanin", "melanin_redness", "tint", "color", "sigma_a", "roughness",
                "radial_roughness", "alpha", "eta")


# -- binding and the scene filter -------------------------------------------------------------------

def usd_prim(stage: Usd.Stage, hair: HairPrim) -> Usd.Prim | None:
    """The USD prim a hair prim was read from (a PointInstancer's instances: their prototype's)."""
    for path in (hair.path, hair.prototype_key):
        if path and "[" not in path:
            prim = stage.GetPrimAtPath(path)
            if prim:
                return prim
    return None


def _surface_sources(material: UsdShade.Material, net: Network) -> list[UsdShade.Shader]:
    """The shaders behind the material's surface outputs, in RENDER_CONTEXTS order, each once."""
    out, seen = [], set()
    for context in RENDER_CONTEXTS:
        output = material.GetSurfaceOutput(context)
        if not output or not output.GetAttr().IsValid():
            continue
        shader = net.terminal(output)
        if shader is not None and str(shader.GetPath()) not in seen:
            seen.add(str(shader.GetPath()))
            out.append(shader)
    return out


def _defining_file(prim: Usd.Prim) -> str:
    """The file of the prim's strongest opinion: where its network is authored (for messages)."""
    for spec in prim.GetPrimStack():
        if spec.layer.realPath or spec.layer.identifier:
            return spec.layer.realPath or spec.layer.identifier
    return prim.GetStage().GetRootLayer().identifier


def bound_material(stage: Usd.Stage, hair: HairPrim) -> tuple[Usd.Prim | None, UsdShade.Material | None]:
    """(USD prim, the material USD binds to it for the render purpose, else for all purposes)."""
    prim = usd_prim(stage, hair)
    if prim is None:
        return None, None
    material = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(UsdShade.Tokens.full)[0]
    return prim, (material if material else None)


def read_material(prim: Usd.Prim, material: UsdShade.Material, hair: HairPrim, time: Usd.TimeCode,
                  diagnostics) -> HairMaterial:
    """A hair prim's bound material as a HairMaterial. Where it is not understood, one note naming the
    shader; where its network is broken, one warning naming the file and the shader prim (each said once
    per material: Diagnostics keeps notes once, MaterialFilter warnings). Both records have no colour."""
    mat_path = str(material.GetPath())
    where = f"{_defining_file(material.GetPrim())}: material {mat_path}"
    keeps = "the hair bound to it keeps its hairtype's shading"
    rec = HairMaterial(material=mat_path)
    try:
        shaders = _surface_sources(material, Network(prim, hair, time))
        if not shaders:
            diagnostics.note(f"{where} has no surface shader; {keeps}")
            return rec
        unknown = None
        for shader in shaders:
            rec, net = HairMaterial(material=mat_path), Network(prim, hair, time)
            try:
                color = surface(net, shader, rec)
            except NotUnderstood as exc:
                unknown = unknown or (shader, rec, str(exc))
                continue
            rec.understood.extend(net.said)
            rec.curve_color = np.ascontiguousarray(np.clip(color, 0.0, 1.0), np.float32)
            return rec
        shader, rec, what = unknown
        if not rec.shader:
            rec.shader, rec.shader_id = str(shader.GetPath()), base_id(shader)
        detail = "" if what.startswith(f"{rec.shader} (") else f" (it reads {what})"
        diagnostics.note(f"{where}: shader {rec.shader} ({rec.shader_id or 'no info:id'}) is not understood"
                         f"{detail}; {keeps}")
        return rec
    except BadNetwork as exc:
        bad = HairMaterial(material=mat_path, shader=rec.shader, shader_id=rec.shader_id)
        bad.understood.append(f"broken: {exc}")
        diagnostics.warn(f"{where}: broken shading network: {exc}; {keeps}")
        return bad


class MaterialFilter:
    """Scene filter: sets each hair prim's ``material`` (HairMaterial) from its bound material; prims
    without a binding pass through unchanged. Instances of one prototype bound to one material share
    one reading."""

    def __init__(self, source, diagnostics):
        self._source = source
        self.diagnostics = diagnostics
        self._hair: list[HairPrim] | None = None
        self._said: set[str] = set()  # a broken material's warning, once however many prims bind it

    def __getattr__(self, name):  # everything but hair passes through unchanged
        return getattr(self._source, name)

    def note(self, message: str) -> None:
        self.diagnostics.note(message)

    def warn(self, message: str) -> None:
        if self.diagnostics.strict:
            raise InputError(f"{message} (--strict)")
        if message not in self._said:
            self._said.add(message)
            self.diagnostics.warn(message)

    def hair_prims(self) -> list[HairPrim]:
        if self._hair is None:
            self._hair = []
            read: dict[tuple[str, str], HairMaterial] = {}
            bindings: dict[str, tuple] = {}  # a PointInstancer's instances share their prototype's prim
            for hair in self._source.hair_prims():
                where = hair.prototype_key if "[" in hair.path else hair.path
                if where not in bindings:
                    bindings[where] = bound_material(self.stage, hair)
                prim, bound = bindings[where]
                if bound is None:
                    self._hair.append(hair)
                    continue
                key = (hair.prototype_key, str(bound.GetPath()))
                if key not in read:
                    read[key] = read_material(prim, bound, hair, self.time, self)
                self._hair.append(dataclasses.replace(hair, material=read[key]))
        return self._hair


def prim_fiber_params(hair: HairPrim, rows: int) -> list:
    """The fibre parameters of each of a prim's ``rows`` hairtype rows: the bound material's
    (``_core.FiberParams``; a material covers every curve of its prim) where it was understood, else None
    (the row keeps its hairtype's). A per-curve colour stays in ``hair.material.curve_color``."""
    m = hair.material
    params = m.fiber_params() if m is not None and m.is_understood else None
    return [params] * rows
