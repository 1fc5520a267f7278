"""Artist controls over the fibre model (issue 16, Deliver 2), in the spirit of Sadeghi et al. 2010: per
hairtype, per lobe (R, TT, TRT) a colour, an intensity, a shift and a width, plus glints on TRT.

Authored on HairType prims through the ``HairLobesAPI`` schema (schemas/schema.usda, its fallbacks the
physical model's: the core's default ``_core.FiberControls``, which the schema's fallbacks must equal);
materials set the lobe colours their shaders carry (``scene.shader_networks``: MaterialX tint_R / tint_TT /
tint_TRT, Arnold specular_tint / transmission_tint / specular2_tint), which multiply the hairtype's. This
module reads them (``read_artist_controls``: the stage reader gives every HairType record its
``controls``; a control out of the core's range warns, naming the file and prim, and takes its fallback)
and turns them into the core's record (``core_controls``), which ``render.delegate.fiber_rows`` puts in
each hairtype row's ``FiberParams``. ``render.lobe_maps`` looks a lobe's colour map up at each hair's root
uv, per curve (``HairBatch.set_lobe_colors``). Applied by the fibre shading (src/shading/fiber_table.hpp,
FiberModel::evaluate and albedo); ``--shading kajiya-kay`` ignores them.

What they mean for the fibre model's per-lobe terms S_p = M_p Nbar_p, for lobe p with colour c_p,
intensity i_p, shift s_p (degrees) and width w_p (shading/fiber_params.hpp, resolve_fiber):
- S_p -> c_p i_p S_p (colour and intensity scale the lobe alone), in the light's term and in the
  fibre's albedo towards the eye (the dome's and the scattered light's last bounce);
- the lobe's longitudinal variance v_p -> w_p^2 v_p (its width, the standard deviation, times w_p);
- the eye's longitudinal tilt of the lobe (the model's 2 alpha, -alpha, -4 alpha for R, TT, TRT) ->
  that + 2 s_p: the highlight, at half the tilt, moves by s_p degrees towards the root;
- glints: Nbar_TRT(phi) -> Nbar_TRT(phi) + g max_phi(Nbar_TRT) [G(phi - phi_g') + G(phi + phi_g')], G a
  Gaussian of standard deviation ``glint width``, 1 at its centre, phi_g the TRT caustic azimuth of a
  smooth fibre (``_core.fiber_glint_azimuth``; Marschner et al. 2003: h_c^2 = (4 - eta^2) / 3) and
  phi_g' = phi_g (1 + variation u), u a stable per-hair random number in [-1/2, 1/2)
  (``_core.fiber_strand_random`` of the hair's id). Glints are a direct light's: the albedo leaves them out.
The residual lobe (p >= 3) and the light's transport through the mass (dual scattering: the forward and
back fractions, the mass colour, the spread) keep the physical model's, so a control moves its highlight
under every light and nothing else. Energy: with the defaults the model is the physical one, bit for bit
(white furnace bounded); colours and intensities are artist controls, not bounded: an intensity above 1
(or glints) returns more light than arrives.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from pxr import Usd

from hairusd import _core, tokens

CORE_DEFAULTS = _core.FiberControls()  # the controls' defaults, defined once in the core (read-only use)


@dataclass
class Lobe:
    """One lobe's controls (HairLobesAPI's hairusd:lobe:<lobe>:*), the core's defaults by default."""

    color: tuple
    intensity: float
    shift: float  # degrees
    width: float
    color_map: str = ""  # resolved texture path, "" for none

    @classmethod
    def default(cls, lobe: str) -> "Lobe":
        d = getattr(CORE_DEFAULTS, lobe)
        return cls(color=tuple(float(c) for c in d.color), intensity=float(d.intensity), shift=float(d.shift),
                   width=float(d.width))


def _lobes() -> dict:
    return {lobe: Lobe.default(lobe) for lobe in tokens.LOBES}


@dataclass
class ArtistControls:
    """A hairtype's artist controls: ``lobes`` R, TT, TRT (Lobe), and the glints."""

    lobes: dict = field(default_factory=_lobes)
    glint_intensity: float = float(CORE_DEFAULTS.glint_intensity)
    glint_width: float = float(CORE_DEFAULTS.glint_width)  # degrees
    glint_variation: float = float(CORE_DEFAULTS.glint_variation)

    def is_physical(self) -> bool:
        """True where every control is at its default (the physical model)."""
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
    prim applies HairLobesAPI); a colour map that does not resolve keeps the constant, and a control out
    of the core's range takes its fallback, each with a warning naming the file and prim."""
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
    where = f"{prim.GetStage().GetRootLayer().identifier}: {prim.GetPath()}"
    return checked(controls, where, diagnostics)


# the core's names of the controls (FiberParams' range messages) -> the schema's attributes
_ATTRIBUTES = {f"controls.{lobe}.{f}": tokens.lobe_attribute(lobe, f) for lobe in tokens.LOBES
               for f in ("color", "intensity", "shift", "width")}
_ATTRIBUTES.update({"controls.glint_intensity": tokens.GLINT_INTENSITY, "controls.glint_width": tokens.GLINT_WIDTH,
                    "controls.glint_variation": tokens.GLINT_VARIATION})


def _range_error(controls: _core.FiberControls) -> str | None:
    """The core's range check of the controls (FiberParams' construction), in the schema's words; None
    where every control is in range."""
    try:
        _core.FiberParams(controls=controls)
    except ValueError as e:
        text = str(e).replace("FiberParams.", "")
        for field, attr in _ATTRIBUTES.items():
            text = text.replace(field + " ", attr + " ")
        return text
    return None


def checked(controls: ArtistControls, where: str, diagnostics=None) -> ArtistControls:
    """The controls with each one outside the core's range at its fallback, with one warning per control
    (``where``: "file: prim")."""
    base = ArtistControls()

    def problem(trial: ArtistControls) -> str | None:
        return _range_error(core_controls(trial))

    if problem(controls) is None:
        return controls
    for name, lobe in controls.lobes.items():
        for f in ("color", "intensity", "shift", "width"):
            trial = ArtistControls()
            setattr(trial.lobes[name], f, getattr(lobe, f))
            text = problem(trial)
            if text is not None:
                setattr(lobe, f, getattr(base.lobes[name], f))
                if diagnostics is not None:
                    diagnostics.warn(f"{where}: {text}; the fallback {getattr(base.lobes[name], f)} is used")
    for f in ("glint_intensity", "glint_width", "glint_variation"):
        text = problem(dataclasses.replace(base, **{f: getattr(controls, f)}))
        if text is not None:
            setattr(controls, f, getattr(base, f))
            if diagnostics is not None:
                diagnostics.warn(f"{where}: {text}; the fallback {getattr(base, f):g} is used")
    return controls


def core_controls(controls: ArtistControls | None, tints: ArtistControls | None = None) -> _core.FiberControls:
    """The core's record of a hairtype's controls (None: the defaults), each lobe's colour times the
    bound material's tint for it (``tints``: HairMaterial.lobes, whose colours are the shader's tints)."""
    controls = controls if controls is not None else ArtistControls()
    lobes = {}
    for name, lobe in controls.lobes.items():
        color = tuple(float(c) for c in lobe.color)
        if tints is not None:
            color = tuple(c * float(t) for c, t in zip(color, tints.lobes[name].color))
        lobes[name] = _core.FiberLobeControls(color=color, intensity=lobe.intensity, shift=lobe.shift,
                                              width=lobe.width)
    return _core.FiberControls(**lobes, glint_intensity=controls.glint_intensity,
                               glint_width=controls.glint_width, glint_variation=controls.glint_variation)
