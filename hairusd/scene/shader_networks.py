"""Shading networks as hairusd reads them (issue 16): what each understood shader and pattern node means
for the fibre model's record (``scene.materials.HairMaterial``) and the colour the fibres show.

``scene.materials`` finds a hair prim's bound material and its surface shader and calls ``surface``; this
module follows the shader's inputs through their connections (``_Network``: per-curve and root -> tip
values as arrays (N, S, k), cycles and missing nodes raised as ``BadNetwork``, nodes it does not read as
``NotUnderstood``) and maps each shader onto the record's fields:

- MaterialX ``ND_chiang_hair_bsdf``: roughness from ``ND_chiang_hair_roughness`` (longitudinal, azimuthal)
  or inverted from roughness_R's (v, s); ``cuticle_angle`` [0, 1] -> [-90, 90] degrees; ``ior``; absorption
  as ``ND_deon_hair_absorption_from_melanin`` / ``ND_chiang_hair_absorption_from_color`` compute it
  (MaterialX's own formulas and melanin colours: the record's sigma_a, or its colour where the helper's
  radial roughness is the bsdf's), or as authored; under an ``ND_surface`` or alone;
- Arnold ``standard_hair``: melanin and melanin_redness (the core's, Cycles', parametrisation), base x
  base_color as a dye whose absorption adds, roughness (roughness_azimuthal where roughness_anisotropic),
  ior, shift (the cuticle tilt, degrees); specular_tint, transmission_tint and specular2_tint as the R, TT
  and TRT lobes' colours (hairusd.lobes), as chiang_hair_bsdf's tint_R, tint_TT and tint_TRT are;
- the base colour (base x base_color) of Arnold's ``standard_surface`` and MaterialX's
  ``ND_standard_surface_surfaceshader``, and ``UsdPreviewSurface``'s diffuseColor: absorption from colour;
- pattern nodes feeding them: Arnold ``ramp_rgb`` (type v: root -> tip; u: its mean across the fibre;
  custom: of its input), ``user_data_rgb`` / ``user_data_float`` and ``UsdPrimvarReader_float3`` /
  ``_float``, MaterialX ``ND_geompropvalue_color3`` / ``_float`` (a primvar of the hair prim per curve).

Out-of-range values are clamped to the fibre model's ranges and said in the record's ``understood``.
"""
from __future__ import annotations

import math

import numpy as np
from pxr import Usd, UsdGeom, UsdShade

from hairusd import _core
from hairusd.prims import HairPrim, Primvar
from hairusd.scene.primvars import per_curve, strand_samples

STRAND_SAMPLES = 16  # root -> tip samples of a colour that varies along the strand (a ramp of type v)


def as_rgb(v) -> tuple[float, float, float]:
    return tuple(float(x) for x in v)


class NotUnderstood(Exception):
    """A node or input this module does not read: the message names it."""


class BadNetwork(Exception):
    """A broken shading network: the message says where."""


# -- the fibre model's colour <-> absorption, vectorised (constants read from the core) -----------------

def _color_scale(radial_roughness: float) -> float:
    """Chiang et al. 2016's f(b_n): sigma_a = (ln c / f)^2, read from the core's inversion of c = 1/e."""
    return 1.0 / math.sqrt(_core.fiber_sigma_a_from_color([math.exp(-1.0)] * 3, radial_roughness)[0])


_EUMELANIN = np.array(_core.fiber_sigma_a_from_melanin(1.0 - math.exp(-1.0), 0.0), np.float64)  # per unit
_PHEOMELANIN = np.array(_core.fiber_sigma_a_from_melanin(1.0 - math.exp(-1.0), 1.0), np.float64)


def color_of_sigma(sigma: np.ndarray, radial_roughness: float) -> np.ndarray:
    """The colour a mass of fibres of absorption ``sigma`` (..., 3) shows: exp(-sqrt(sigma) f(b_n))."""
    return np.exp(-np.sqrt(np.maximum(sigma, 0.0)) * _color_scale(radial_roughness))


def sigma_of_color(color: np.ndarray, radial_roughness: float) -> np.ndarray:
    """Chiang's inversion (the core's fiber_sigma_a_from_color), vectorised over (..., 3)."""
    c = np.clip(color, 1e-4, 1.0)
    return (np.log(c) / _color_scale(radial_roughness)) ** 2


def sigma_of_melanin(melanin: np.ndarray, redness: np.ndarray) -> np.ndarray:
    """The core's melanin parametrisation (Cycles'), vectorised: (..., 1) inputs -> (..., 3)."""
    m, r = np.clip(melanin, 0.0, 1.0), np.clip(redness, 0.0, 1.0)
    conc = -np.log(np.maximum(1.0 - m, 1e-4))
    return conc * (1.0 - r) * _EUMELANIN + conc * r * _PHEOMELANIN


# -- reading a network ------------------------------------------------------------------------------

def _const(value) -> np.ndarray:
    """A constant input as (1, 1, k)."""
    return np.asarray(value, np.float64).reshape(1, 1, -1)


def base_id(shader: UsdShade.Shader) -> str:
    sid = shader.GetShaderId() or ""
    return sid.split("::")[0]  # Houdini's versioned ids (arnold:ramp_rgb::2)


class Network:
    """Reads a shader network's inputs as arrays (N, S, k): N 1 or one per curve, S 1 or root -> tip
    samples, k the components. Follows connections (through NodeGraph and Material interface inputs)
    and keeps a stack of the nodes being read, for cycles."""

    def __init__(self, prim: Usd.Prim, hair: HairPrim, time: Usd.TimeCode):
        self.prim, self.hair, self.time = prim, hair, time
        self._stack: list[str] = []
        self.said: list[str] = []  # what the pattern nodes did, for ``understood``

    def value(self, shader: UsdShade.Shader, name: str, default) -> np.ndarray:
        inp = shader.GetInput(name)
        return self._input(inp, _const(default)) if inp else _const(default)

    def connected(self, shader: UsdShade.Shader, name: str):
        """(source shader, output name) of an input's connection, or None."""
        inp = shader.GetInput(name)
        if not inp:
            return None
        return self._source(inp)

    def _source(self, inp):
        """Where an input (or a NodeGraph's output) takes its value: (shader, output name), ("interface",
        input) for an unconnected interface input, or None. Follows NodeGraph and Material interface
        inputs and NodeGraph outputs to the shader behind them."""
        sources, invalid = inp.GetConnectedSources()
        if invalid:
            raise BadNetwork(f"{inp.GetAttr().GetPath()} connects to {invalid[0]}, which does not exist")
        if not sources:
            return None
        src = sources[0]
        prim = src.source.GetPrim()
        through_graph = src.sourceType == UsdShade.AttributeType.Output and not prim.IsA(UsdShade.Shader) \
            and prim.IsA(UsdShade.NodeGraph)
        if src.sourceType == UsdShade.AttributeType.Input or through_graph:
            outer = src.source.GetInput(src.sourceName) if not through_graph else \
                UsdShade.NodeGraph(prim).GetOutput(src.sourceName)
            key = str(outer.GetAttr().GetPath())
            if key in self._stack:
                raise BadNetwork(f"connection cycle through {key}")
            self._stack.append(key)
            try:
                found = self._source(outer)
            finally:
                self._stack.pop()
            if found is None and through_graph:
                raise BadNetwork(f"{key} is connected to nothing")
            return found or ("interface", outer)
        return UsdShade.Shader(prim), str(src.sourceName)

    def terminal(self, output: UsdShade.Output) -> UsdShade.Shader | None:
        """The shader a Material's terminal output connects to (through NodeGraph outputs), or None."""
        found = self._source(output)
        return found[0] if found is not None and found[0] != "interface" else None

    def _input(self, inp: UsdShade.Input, default: np.ndarray) -> np.ndarray:
        src = self._source(inp)
        if src is None:
            v = inp.Get(self.time)
            return default if v is None else _const(v)
        if src[0] == "interface":
            v = src[1].Get(self.time)
            return default if v is None else _const(v)
        return self.node(src[0], default)

    def node(self, shader: UsdShade.Shader, default: np.ndarray) -> np.ndarray:
        """A pattern node's output value."""
        path = str(shader.GetPath())
        if not shader.GetPrim().IsValid() or not shader.GetPrim().IsA(UsdShade.Shader):
            raise BadNetwork(f"{path} is not a shader")
        if path in self._stack:
            raise BadNetwork(f"connection cycle through {path}")
        sid = base_id(shader)
        read = PATTERN_NODES.get(sid)
        if read is None:
            raise NotUnderstood(f"{path} ({sid or 'no info:id'})")
        self._stack.append(path)
        try:
            return read(self, shader, default)
        finally:
            self._stack.pop()

    def primvar(self, name: str, default: np.ndarray) -> np.ndarray:
        """A primvar of the hair prim: (1, 1, k) constant, (C, 1, k) uniform (varying: each curve's root),
        (C, S, k) vertex, root -> tip; ``default`` where there is none."""
        pv_name = name if name.startswith("primvars:") else f"primvars:{name}"
        pv = UsdGeom.PrimvarsAPI(self.prim).FindPrimvarWithInheritance(pv_name)
        values = pv.ComputeFlattened(self.time) if pv else None
        if values is None or len(values) == 0:
            self.said.append(f"primvar {name} missing: its default")
            return default
        k = default.shape[-1]
        vals = np.asarray(values, np.float64).reshape(len(values), -1)
        interp = str(pv.GetInterpolation())
        if vals.shape[1] != k:
            raise BadNetwork(f"{self.hair.path}: primvar {pv_name} has {vals.shape[1]} components, the node "
                             f"reads {k}")
        need = {"constant": None, "uniform": self.hair.curve_count, "vertex": self.hair.point_count}
        if interp in need and need[interp] is not None and len(vals) != need[interp]:
            raise BadNetwork(f"{self.hair.path}: primvar {pv_name} ({interp}) has {len(vals)} values for "
                             f"{need[interp]} {'curves' if interp == 'uniform' else 'points'}")
        self.said.append(f"primvar {name} ({interp})")
        if interp == "constant":
            return vals[:1].reshape(1, 1, k)
        if interp == "vertex":  # along each strand, as the display colour is drawn
            return strand_samples(vals, self.hair, STRAND_SAMPLES).astype(np.float64)
        rows = per_curve(Primvar(pv_name, vals, interp), self.hair)  # uniform; varying: each root's
        return np.asarray(rows, np.float64).reshape(-1, 1, k)


# -- pattern nodes: (network, shader, default) -> (N, S, k) ----------------------------------------------

def _ramp_curve(positions, colors, interps, t: np.ndarray) -> np.ndarray:
    """An Arnold ramp at t (..., 1) -> (..., 3): the key interval's interpolation (0 constant, 1 linear,
    others smooth: Catmull-Rom through the neighbouring keys)."""
    order = np.argsort(positions, kind="stable")
    p, c = np.asarray(positions, np.float64)[order], np.asarray(colors, np.float64).reshape(-1, 3)[order]
    kinds = np.asarray(interps if len(interps) == len(p) else [1] * len(p), np.int64)[order]
    x = np.clip(t[..., 0], p[0], p[-1])
    i = np.clip(np.searchsorted(p, x, side="right") - 1, 0, len(p) - 1)
    j = np.minimum(i + 1, len(p) - 1)
    span = np.where(j > i, p[j] - p[i], 1.0)
    f = np.where(j > i, (x - p[i]) / span, 0.0)[..., None]
    kind = kinds[i][..., None]
    lin = c[i] + (c[j] - c[i]) * f
    h, k = c[np.maximum(i - 1, 0)], c[np.minimum(j + 1, len(p) - 1)]
    smooth = 0.5 * ((2 * c[i]) + (-h + c[j]) * f + (2 * h - 5 * c[i] + 4 * c[j] - k) * f ** 2
                    + (-h + 3 * c[i] - 3 * c[j] + k) * f ** 3)
    return np.where(kind == 0, c[i], np.where(kind == 1, lin, smooth))


def _array_input(shader: UsdShade.Shader, name: str, time) -> list:
    """A ramp's key array as authored; a connection to the array or to one of its elements (arnold-usd's
    ``inputs:color:i0``) is not read."""
    inp = shader.GetInput(name)
    if not inp:
        return []
    if inp.GetAttr().HasAuthoredConnections():
        raise NotUnderstood(f"{shader.GetPath()}.inputs:{name}: a ramp's keys fed by a node")
    for element in shader.GetPrim().GetPropertyNames():
        if element.startswith(f"inputs:{name}:i") and shader.GetPrim().GetAttribute(element).HasAuthoredConnections():
            raise NotUnderstood(f"{shader.GetPath()}.{element}: a ramp key fed by a node")
    v = inp.Get(time)
    return list(v) if v is not None else []


def _ramp_rgb(net: Network, shader: UsdShade.Shader, default: np.ndarray) -> np.ndarray:
    positions = _array_input(shader, "position", net.time)
    colors = _array_input(shader, "color", net.time)
    interps = _array_input(shader, "interpolation", net.time)
    if not positions or len(positions) != len(colors):
        raise BadNetwork(f"{shader.GetPath()}: ramp_rgb with {len(positions)} positions and {len(colors)} colours")
    kind = str(shader.GetInput("type").Get(net.time) if shader.GetInput("type") else "v")
    if kind == "v":  # along the strand, root (0) -> tip (1)
        t = np.linspace(0.0, 1.0, STRAND_SAMPLES).reshape(1, -1, 1)
        what = "root -> tip"
    elif kind == "u":  # across the fibre: the ribbon has one colour across, the ramp's mean
        t = np.linspace(0.0, 1.0, 65).reshape(1, -1, 1)
        out = _ramp_curve(positions, colors, interps, t).mean(axis=1, keepdims=True)
        net.said.append(f"ramp_rgb u ({len(positions)} keys): its mean across the fibre")
        return out
    elif kind == "custom":
        t = net.value(shader, "input", 0.0)
        what = "of its input"
    else:
        raise NotUnderstood(f"{shader.GetPath()}: ramp_rgb type {kind}")
    net.said.append(f"ramp_rgb {kind} ({len(positions)} keys, {what})")
    return _ramp_curve(positions, colors, interps, t)


def _user_data(components: int):
    def read(net: Network, shader: UsdShade.Shader, default: np.ndarray) -> np.ndarray:
        name = shader.GetInput("attribute").Get(net.time) if shader.GetInput("attribute") else None
        fallback = net.value(shader, "default", [0.0] * components)  # Arnold's own default: black / 0
        if not name:
            raise BadNetwork(f"{shader.GetPath()}: user data without an attribute name")
        return net.primvar(str(name), fallback)
    return read


def _primvar_reader(components: int, name_input: str, fallback_input: str):
    def read(net: Network, shader: UsdShade.Shader, default: np.ndarray) -> np.ndarray:
        name = shader.GetInput(name_input).Get(net.time) if shader.GetInput(name_input) else None
        fallback = net.value(shader, fallback_input, [0.0] * components)
        if not name:
            raise BadNetwork(f"{shader.GetPath()}: primvar reader without a primvar name")
        return net.primvar(str(name), fallback)
    return read


PATTERN_NODES = {
    "arnold:ramp_rgb": _ramp_rgb,
    "arnold:user_data_rgb": _user_data(3),
    "arnold:user_data_float": _user_data(1),
    "UsdPrimvarReader_float3": _primvar_reader(3, "varname", "fallback"),
    "UsdPrimvarReader_float": _primvar_reader(1, "varname", "fallback"),
    "ND_geompropvalue_color3": _primvar_reader(3, "geomprop", "default"),
    "ND_geompropvalue_float": _primvar_reader(1, "geomprop", "default"),
}


# -- surface shaders: (network, shader, record) -> record with its colour -----------------------------------

def _mean(arr: np.ndarray):
    flat = arr.reshape(-1, arr.shape[-1]).mean(axis=0)
    return float(flat[0]) if len(flat) == 1 else as_rgb(flat)


def _varies(arr: np.ndarray) -> bool:
    return arr.shape[0] * arr.shape[1] > 1 and bool(np.ptp(arr.reshape(-1, arr.shape[-1]), axis=0).max() > 0)


def _clamp(m, name: str, value: float, lo: float, hi: float) -> float:
    if not lo <= value <= hi:
        m.understood.append(f"{name} {value:g} clamped to [{lo:g}, {hi:g}]")
    return min(max(value, lo), hi)


def _describe(arr: np.ndarray) -> str:
    if _varies(arr):
        return "per curve" if arr.shape[1] == 1 else ("root -> tip" if arr.shape[0] == 1 else "per curve, root -> tip")
    v = _mean(arr)
    return f"{v:.4g}" if isinstance(v, float) else "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def _set_lobes(m, roughness: float, radial: float, alpha: float, eta: float) -> None:
    m.roughness = _clamp(m, "roughness", roughness, 0.01, 1.0)
    m.radial_roughness = _clamp(m, "radial roughness", radial, 0.02, 1.0)
    m.alpha = _clamp(m, "cuticle tilt", alpha, -20.0, 20.0)
    m.eta = _clamp(m, "ior", eta, 1.0001, 3.0)
    m.understood.append(f"roughness {m.roughness:.4g}, radial {m.radial_roughness:.4g}, "
                        f"tilt {m.alpha:.4g} deg, ior {m.eta:.4g}")


def _color_mode(m, color: np.ndarray, label: str) -> np.ndarray:
    """Absorption from a colour (Chiang's inversion): the record's colour, the fibres show it."""
    color = np.clip(color, 0.0, 1.0)
    m.absorption = _core.FiberAbsorption.COLOR
    m.color = _mean(color)
    m.understood.insert(0, f"{label} {_describe(color)}")
    return color


def _standard_hair(net: Network, shader: UsdShade.Shader, m) -> np.ndarray:
    """Arnold standard_hair: melanin, redness and base colour (a dye: absorptions add), roughness
    (azimuthal where roughness_anisotropic), ior, shift (the cuticle tilt, degrees)."""
    dye = np.clip(net.value(shader, "base", 1.0) * net.value(shader, "base_color", (1.0, 1.0, 1.0)), 0.0, 1.0)
    melanin = net.value(shader, "melanin", 1.0)
    redness = net.value(shader, "melanin_redness", 0.5)
    rough = net.value(shader, "roughness", 0.2)
    aniso = shader.GetInput("roughness_anisotropic")
    radial = net.value(shader, "roughness_azimuthal", 0.2) if aniso and aniso.Get(net.time) else rough
    _set_lobes(m, _mean(rough), _mean(radial), _mean(net.value(shader, "shift", 3.0)),
               _mean(net.value(shader, "ior", 1.55)))
    _lobe_tints(net, shader, m, {"R": "specular_tint", "TT": "transmission_tint", "TRT": "specular2_tint"})
    if not np.any(melanin > 0):  # no melanin: the base colour is the hair's colour
        return _color_mode(m, dye, "base colour")
    m.absorption = _core.FiberAbsorption.MELANIN
    m.melanin = _clamp(m, "melanin", _mean(melanin), 0.0, 1.0)
    m.melanin_redness = _clamp(m, "melanin redness", _mean(redness), 0.0, 1.0)
    m.tint = _mean(dye)
    m.understood.insert(0, f"melanin {_describe(melanin)}, redness {_describe(redness)}, dye {_describe(dye)}")
    sigma = sigma_of_melanin(melanin, redness) + sigma_of_color(dye, m.radial_roughness)
    return color_of_sigma(sigma, m.radial_roughness)


def _base_color_only(base_default: float, color_default):
    def read(net: Network, shader: UsdShade.Shader, m) -> np.ndarray:
        """A surface shader on hair: its base colour (base x base_color) as the fibres' colour."""
        color = net.value(shader, "base", base_default) * net.value(shader, "base_color", color_default)
        return _color_mode(m, color, "base colour")
    return read


def _preview_surface(net: Network, shader: UsdShade.Shader, m) -> np.ndarray:
    return _color_mode(m, net.value(shader, "diffuseColor", (0.18, 0.18, 0.18)), "diffuseColor")


def _invert(poly, target: float) -> float:
    """The b in [0, 1] with poly(b) = target (poly increasing), by bisection; 1 where it is beyond."""
    lo, hi = 0.0, 1.0
    if target >= poly(hi):
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if poly(mid) < target else (lo, mid)
    return 0.5 * (lo + hi)


def _chiang_roughness(net: Network, shader: UsdShade.Shader, m) -> tuple[float, float]:
    """(longitudinal, azimuthal) roughness of a chiang_hair_bsdf: from its ND_chiang_hair_roughness, or
    inverted from roughness_R's (v, s) (MaterialX: v = (0.726 b + 0.812 b^2 + 3.7 b^20)^2,
    s = 0.265 b_n + 1.194 b_n^2 + 5.372 b_n^22)."""
    src = net.connected(shader, "roughness_R")
    if src is not None and src[0] != "interface" and base_id(src[0]) == "ND_chiang_hair_roughness":
        node = src[0]
        scales = (_mean(net.value(node, "scale_TT", 0.5)), _mean(net.value(node, "scale_TRT", 2.0)))
        if scales != (0.5, 2.0):
            m.understood.append(f"scale_TT/TRT {scales[0]:g}/{scales[1]:g} not represented (the model's own)")
        return _mean(net.value(node, "longitudinal", 0.1)), _mean(net.value(node, "azimuthal", 0.2))
    if src is not None and src[0] != "interface":
        raise NotUnderstood(f"{src[0].GetPath()} ({base_id(src[0]) or 'no info:id'}) feeding roughness_R")
    v, s = net.value(shader, "roughness_R", (0.1, 0.1)).reshape(-1)[:2]
    beta = _invert(lambda b: (0.726 * b + 0.812 * b * b + 3.7 * b ** 20) ** 2, float(v))
    beta_n = _invert(lambda b: 0.265 * b + 1.194 * b * b + 5.372 * b ** 22, float(s))
    return beta, beta_n


def _chiang_absorption(net: Network, shader: UsdShade.Shader, m) -> np.ndarray:
    """absorption_coefficient of a chiang_hair_bsdf (per unit radius, as the model's sigma_a): from its
    helper node, computed as MaterialX defines the helpers, or as authored. Returns the fibres' colour."""
    src = net.connected(shader, "absorption_coefficient")
    node = src[0] if src is not None and src[0] != "interface" else None
    kind = base_id(node) if node is not None else ""
    if kind == "ND_deon_hair_absorption_from_melanin":
        conc = net.value(node, "melanin_concentration", 0.25)
        red = net.value(node, "melanin_redness", 0.5)
        eu = net.value(node, "eumelanin_color", (0.657704, 0.498077, 0.254107))
        ph = net.value(node, "pheomelanin_color", (0.829444, 0.670320, 0.349938))
        amount = -np.log(np.maximum(1.0 - conc, 1e-4))
        sigma = np.maximum(amount * (1 - red) * -np.log(np.maximum(eu, 1e-6))
                           + amount * red * -np.log(np.maximum(ph, 1e-6)), 0.0)
        m.melanin, m.melanin_redness = _mean(np.clip(conc, 0, 1)), _mean(np.clip(red, 0, 1))
        m.understood.insert(0, f"absorption from melanin {_describe(conc)}, redness {_describe(red)}")
    elif kind == "ND_chiang_hair_absorption_from_color":
        color = np.clip(net.value(node, "color", (1.0, 1.0, 1.0)), 0.001, 1.0)
        b = _mean(net.value(node, "azimuthal_roughness", 0.2))
        sigma = sigma_of_color(color, b)  # the colour is at least 0.001: the clamp at 1e-4 changes nothing
        if abs(b - m.radial_roughness) < 1e-6:  # the record's own inversion gives the same absorption
            m.absorption, m.color = _core.FiberAbsorption.COLOR, _mean(color)
            m.understood.insert(0, f"absorption from colour {_describe(color)}")
            return color_of_sigma(sigma, m.radial_roughness)
        m.understood.insert(0, f"absorption from colour {_describe(color)} at radial roughness {b:.4g}")
    elif node is not None:
        sigma = net.node(node, _const((0.0, 0.0, 0.0)))
    else:
        sigma = np.maximum(net.value(shader, "absorption_coefficient", (0.0, 0.0, 0.0)), 0.0)
        m.understood.insert(0, f"absorption {_describe(sigma)}")
    m.absorption = _core.FiberAbsorption.SIGMA_A
    m.sigma_a = _mean(sigma)
    return color_of_sigma(sigma, m.radial_roughness)


def _chiang_hair(net: Network, shader: UsdShade.Shader, m) -> np.ndarray:
    """MaterialX chiang_hair_bsdf: roughness, ior, cuticle_angle ([0, 1] -> [-90, 90] degrees) and the
    absorption; the per-lobe tints are not part of the record."""
    beta, beta_n = _chiang_roughness(net, shader, m)
    angle = _mean(net.value(shader, "cuticle_angle", 0.5))
    _set_lobes(m, beta, beta_n, (angle - 0.5) * 180.0, _mean(net.value(shader, "ior", 1.55)))
    _lobe_tints(net, shader, m, {"R": "tint_R", "TT": "tint_TT", "TRT": "tint_TRT"})
    return _chiang_absorption(net, shader, m)


def _lobe_tints(net: Network, shader: UsdShade.Shader, m, inputs: dict) -> None:
    """A shader's per-lobe tints as the record's lobe colours (hairusd.lobes; their mean where they vary)."""
    for lobe, name in inputs.items():
        tint = net.value(shader, name, (1.0, 1.0, 1.0))
        if np.allclose(tint, 1.0):
            continue
        m.lobes.lobes[lobe].color = as_rgb(np.clip(tint.reshape(-1, 3).mean(axis=0), 0.0, None))
        m.understood.append(f"{name} {_describe(tint)}: the {lobe} lobe's colour")


def _mtlx_surface(net: Network, shader: UsdShade.Shader, m) -> np.ndarray:
    """ND_surface: what its bsdf is."""
    src = net.connected(shader, "bsdf")
    if src is None or src[0] == "interface":
        raise NotUnderstood(f"{shader.GetPath()} (ND_surface without a bsdf)")
    return surface(net, src[0], m)


SURFACE_SHADERS = {
    "arnold:standard_hair": _standard_hair,
    "arnold:standard_surface": _base_color_only(0.8, (1.0, 1.0, 1.0)),
    "ND_standard_surface_surfaceshader": _base_color_only(1.0, (0.8, 0.8, 0.8)),
    "ND_chiang_hair_bsdf": _chiang_hair,
    "ND_surface": _mtlx_surface,
    "UsdPreviewSurface": _preview_surface,
}


def surface(net: Network, shader: UsdShade.Shader, m) -> np.ndarray:
    sid = base_id(shader)
    read = SURFACE_SHADERS.get(sid)
    if read is None:
        raise NotUnderstood(f"{shader.GetPath()} ({sid or 'no info:id'})")
    if sid != "ND_surface":
        m.shader, m.shader_id = str(shader.GetPath()), sid
    return read(net, shader, m)
