"""Artist controls over the fibre model (issue 16, Deliver 2), in the spirit of Sadeghi et al. 2010: per
hairtype, per lobe (R, TT, TRT) a colour, an intensity, a shift and a width, plus glints on TRT.

Authored on HairType prims through the ``HairLobesAPI`` schema (schemas/schema.usda, its fallbacks the
physical model's); materials set the lobe colours their shaders carry (``scene.shader_networks``: MaterialX
tint_R / tint_TT / tint_TRT, Arnold specular_tint / transmission_tint / specular2_tint). This module reads
them (``read_artist_controls``: the stage reader gives every HairType record its ``controls``) and defines
what they mean for the fibre model (``lobe_terms``), for the fibre shading (src/shading, the fibre
model's per-lobe terms S_p = M_p N_p A_p) to apply. Not yet applied: the renderer reads the controls
and ``info`` reports them, but the shader renders the physical model whatever they say (issue 16).
``render.lobe_maps`` looks a lobe's colour map up at each hair's root uv, as the hairtype's colour maps
are.

The mapping, for lobe p with colour c_p, intensity i_p, shift s_p (degrees) and width w_p:
- S_p -> c_p i_p S_p (colour and intensity scale the lobe alone);
- the lobe's longitudinal variance v_p -> w_p^2 v_p (its width, the standard deviation, times w_p);
- the eye's longitudinal tilt of the lobe (the model's 2 alpha, -alpha, -4 alpha for R, TT, TRT) ->
  that + 2 s_p: the highlight, at half the tilt, moves by s_p degrees towards the root;
- glints: N_TRT(phi) -> N_TRT(phi) + g max(N_TRT) [G(phi - phi_g) + G(phi + phi_g)] / 2, with G a
  Gaussian of standard deviation ``glint width`` normalised to 1 at its centre and phi_g the TRT caustic
  azimuth of a smooth fibre (``glint_azimuth``; Marschner et al. 2003: h_c^2 = (4 - eta^2) / 3), varied
  per strand by up to ``glint variation`` x phi_g (a stable per-hair random number in [-1/2, 1/2]).
The residual lobe (p >= 3) and the multiple scattering keep the physical model's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pxr import Usd

from hairusd import defaults, tokens


def _fallback(name: str):
    return defaults.HAIR_LOBES.value(name)


@dataclass
class Lobe:
    """One lobe's controls (HairLobesAPI's hairusd:lobe:<lobe>:*), the schema's fallbacks by default."""

    color: tuple
    intensity: float
    shift: float  # degrees
    width: float
    color_map: str = ""  # resolved texture path, "" for none

    @classmethod
    def default(cls, lobe: str) -> "Lobe":
        return cls(color=tuple(float(c) for c in _fallback(tokens.lobe_attribute(lobe, "color"))),
                   intensity=float(_fallback(tokens.lobe_attribute(lobe, "intensity"))),
                   shift=float(_fallback(tokens.lobe_attribute(lobe, "shift"))),
                   width=float(_fallback(tokens.lobe_attribute(lobe, "width"))))


def _lobes() -> dict:
    return {lobe: Lobe.default(lobe) for lobe in tokens.LOBES}


@dataclass
class ArtistControls:
    """A hairtype's artist controls: ``lobes`` R, TT, TRT (Lobe), and the glints."""

    lobes: dict = field(default_factory=_lobes)
    glint_intensity: float = float(_fallback(tokens.GLINT_INTENSITY))
    glint_width: float = float(_fallback(tokens.GLINT_WIDTH))  # degrees
    glint_variation: float = float(_fallback(tokens.GLINT_VARIATION))

    def is_physical(self) -> bool:
        """True where every control is at the schema's fallback (the physical model)."""
        return self == ArtistControls()

    def changed(self) -> list[str]:
        """The controls away from the physical model's, in words (for ``hairusd info``)."""
        def text(v) -> str:
            return "(" + ", ".join(f"{c:g}" for c in v) + ")" if isinstance(v, tuple) else \
                (f"{v:g}" if isinstance(v, float) else str(v))

        base, out = ArtistControls(), []
        for name, lobe in self.lobes.items():
            for f in ("color", "intensity", "shift", "width", "color_map"):
                if getattr(lobe, f) != getattr(base.lobes[name], f):
                    out.append(f"{name} {f.replace('_', ' ')} {text(getattr(lobe, f))}")
        for f in ("glint_intensity", "glint_width", "glint_variation"):
            if getattr(self, f) != getattr(base, f):
                out.append(f"{f.replace('_', ' ')} {getattr(self, f):g}")
        return out


def read_artist_controls(prim: Usd.Prim, time, diagnostics=None) -> ArtistControls:
    """A HairType prim's controls: authored values, else the schema's fallbacks (whether or not the
    prim applies HairLobesAPI); a colour map that does not resolve keeps the constant, with a warning."""
    def get(name, fallback):
        attr = prim.GetAttribute(name)
        value = attr.Get(time) if attr else None
        return fallback if value is None else value

    controls = ArtistControls()
    for name, lobe in controls.lobes.items():
        lobe.color = tuple(float(c) for c in get(tokens.lobe_attribute(name, "color"), lobe.color))
        for f in ("intensity", "shift", "width"):
            setattr(lobe, f, float(get(tokens.lobe_attribute(name, f), getattr(lobe, f))))
        asset = get(tokens.lobe_attribute(name, "colorMap"), None)
        if asset is not None and asset.path:
            lobe.color_map = asset.resolvedPath or ""
            if not lobe.color_map and diagnostics is not None:
                diagnostics.warn(f"{prim.GetStage().GetRootLayer().identifier}: {prim.GetPath()}: texture "
                                 f"'{asset.path}' not found; the constant {name} colour is used")
    controls.glint_intensity = float(get(tokens.GLINT_INTENSITY, controls.glint_intensity))
    controls.glint_width = float(get(tokens.GLINT_WIDTH, controls.glint_width))
    controls.glint_variation = float(get(tokens.GLINT_VARIATION, controls.glint_variation))
    return controls


def glint_azimuth(eta: float) -> float:
    """The TRT caustic azimuth (radians, in (0, pi]) of a smooth fibre of index eta seen at theta = 0:
    phi(h) = 4 gamma_t - 2 gamma_i + 2 pi at h_c = sqrt((4 - eta^2) / 3), where d phi / d h = 0; a fibre
    with eta >= 2 has no TRT caustic (0)."""
    if eta >= 2.0:
        return 0.0
    h = math.sqrt((4.0 - eta * eta) / 3.0)
    phi = 4.0 * math.asin(h / eta) - 2.0 * math.asin(h) + 2.0 * math.pi
    phi = math.remainder(phi, 2.0 * math.pi)
    return abs(phi)


@dataclass
class LobeTerms:
    """What the fibre shading applies for one hairtype (the module docstring's mapping), lobes R, TT, TRT
    in that order."""

    weight: np.ndarray  # (3, 3) RGB factor of each lobe: colour x intensity
    variance_scale: np.ndarray  # (3,) factor of each lobe's longitudinal variance: width^2
    eye_tilt_deg: np.ndarray  # (3,) the eye's longitudinal tilt of each lobe, degrees
    glint_intensity: float
    glint_width_rad: float
    glint_azimuth_rad: float
    glint_variation: float


def lobe_terms(controls: ArtistControls, alpha_deg: float, eta: float) -> LobeTerms:
    """The controls' terms for a fibre of cuticle tilt ``alpha_deg`` and index ``eta`` (FiberParams'
    alpha and eta). The physical model's: weights 1, variance scales 1, tilts (2, -1, -4) x alpha, no glint."""
    lobes = [controls.lobes[name] for name in tokens.LOBES]
    model_tilt = np.array([2.0, -1.0, -4.0]) * alpha_deg
    return LobeTerms(
        weight=np.array([np.asarray(lb.color, np.float64) * lb.intensity for lb in lobes]),
        variance_scale=np.array([lb.width ** 2 for lb in lobes]),
        eye_tilt_deg=model_tilt + 2.0 * np.array([lb.shift for lb in lobes]),
        glint_intensity=controls.glint_intensity,
        glint_width_rad=math.radians(controls.glint_width),
        glint_azimuth_rad=glint_azimuth(eta),
        glint_variation=controls.glint_variation,
    )
