"""The preview's artist-control edits (hairusd.lobes.ArtistControls of one hairtype at a time) and their
write-back to the stage.

- ``CONTROLS``: what the sliders and ``--lobe NAME=VALUE`` edit: per lobe (R, TT, TRT) intensity, shift
  (degrees) and width, and the glints' intensity, width and variation; a lobe's colour is given on the
  command line as three numbers (``--lobe TRT.color=1,0.8,0.6``), not on a slider.
- ``apply_edit``: one edit onto a controls record.
- ``write_controls``: authors the controls that differ from what the stage holds as ``hairusd:lobe:*`` /
  ``hairusd:glint:*`` attributes on the HairType prim, applying HairLobesAPI, in the layer that defines
  the prim where that file is writable, else in the root layer (an over), written atomically (a
  temporary beside the file renamed onto it: hairusd/io/atomic.py, as the bake writes); the rest of the
  layer is copied as it is. Returns one line saying what file and prim it changed.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from pxr import Gf, Sdf, Tf, Usd

from hairusd import tokens
from hairusd.errors import InputError
from hairusd.io import atomic
from hairusd.lobes import ArtistControls, read_artist_controls


@dataclass(frozen=True)
class Control:
    name: str  # "R.intensity", "glint.width", ...
    attribute: str
    lo: float  # the slider's range
    hi: float


def _controls() -> tuple[Control, ...]:
    out = []
    for lobe in tokens.LOBES:
        out += [Control(f"{lobe}.intensity", tokens.lobe_attribute(lobe, "intensity"), 0.0, 4.0),
                Control(f"{lobe}.shift", tokens.lobe_attribute(lobe, "shift"), -10.0, 10.0),
                Control(f"{lobe}.width", tokens.lobe_attribute(lobe, "width"), 0.25, 4.0)]
    out += [Control("glint.intensity", tokens.GLINT_INTENSITY, 0.0, 4.0),
            Control("glint.width", tokens.GLINT_WIDTH, 0.5, 30.0),
            Control("glint.variation", tokens.GLINT_VARIATION, 0.0, 1.0)]
    return tuple(out)


CONTROLS = _controls()
CONTROL_NAMES = tuple(c.name for c in CONTROLS) + tuple(f"{lobe}.color" for lobe in tokens.LOBES)


def get_value(controls: ArtistControls, name: str):
    group, field = name.split(".")
    if group == "glint":
        return getattr(controls, f"glint_{field}")
    return getattr(controls.lobes[group], field)


def apply_edit(controls: ArtistControls, name: str, value) -> None:
    """Sets control ``name`` (CONTROL_NAMES) of ``controls``: a float, or three floats for a colour."""
    if name not in CONTROL_NAMES:
        raise InputError(f"--lobe {name}: unknown control (one of {', '.join(CONTROL_NAMES)})")
    group, field = name.split(".")
    if field == "color":
        rgb = tuple(float(v) for v in value)
        if len(rgb) != 3 or min(rgb) < 0:
            raise InputError(f"--lobe {name}: a colour is three numbers >= 0, e.g. {name}=1,0.8,0.6")
        controls.lobes[group].color = rgb
    elif group == "glint":
        setattr(controls, f"glint_{field}", float(value))
    else:
        setattr(controls.lobes[group], field, float(value))


def parse_edit(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` (``R.intensity=1.5``, ``TRT.color=1,0.8,0.6``) as (name, value)."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or name not in CONTROL_NAMES:
        raise InputError(f"--lobe {text}: expected NAME=VALUE with NAME one of {', '.join(CONTROL_NAMES)}")
    try:
        parts = [float(v) for v in value.split(",")]
    except ValueError:
        raise InputError(f"--lobe {text}: {value!r} is not a number") from None
    if name.endswith(".color"):
        return name, parts
    if len(parts) != 1:
        raise InputError(f"--lobe {text}: one number expected")
    return name, parts[0]


def _values(controls: ArtistControls) -> dict[str, tuple[Sdf.ValueTypeName, object]]:
    """Every control (but the colour maps) by attribute name, with its USD type and value."""
    out = {}
    for lobe in tokens.LOBES:
        lb = controls.lobes[lobe]
        out[tokens.lobe_attribute(lobe, "color")] = (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(*lb.color))
        for field in ("intensity", "shift", "width"):
            out[tokens.lobe_attribute(lobe, field)] = (Sdf.ValueTypeNames.Float, float(getattr(lb, field)))
    for attr, field in ((tokens.GLINT_INTENSITY, "intensity"), (tokens.GLINT_WIDTH, "width"),
                        (tokens.GLINT_VARIATION, "variation")):
        out[attr] = (Sdf.ValueTypeNames.Float, float(getattr(controls, f"glint_{field}")))
    return out


def _writable(layer: Sdf.Layer) -> bool:
    path = layer.realPath
    if layer.anonymous or not path or not os.path.isfile(path):
        return False
    return (not atomic.is_read_only(path) and os.access(path, os.W_OK)
            and os.access(os.path.dirname(os.path.abspath(path)), os.W_OK))


def _target(stage: Usd.Stage, prim: Usd.Prim) -> tuple[Sdf.Layer, Sdf.Path]:
    """The layer that defines the prim and the prim's path there, where writable; else the root layer."""
    for spec in prim.GetPrimStack():
        if spec.specifier == Sdf.SpecifierDef:
            if _writable(spec.layer):
                return spec.layer, spec.path
            break
    return stage.GetRootLayer(), prim.GetPath()


def _export(layer: Sdf.Layer, target: str) -> None:
    """The edited copy into a temporary beside the target, renamed onto it (the target's format kept)."""
    tmp = atomic.temp_beside(target, create=False)
    args = {}
    if target.lower().endswith(".usd"):
        with open(target, "rb") as f:
            args["format"] = "usdc" if f.read(8) == b"PXR-USDC" else "usda"
    try:
        ok = layer.Export(tmp, args=args)
    except Tf.ErrorException:
        ok = False
    if not ok:
        atomic.discard(tmp)
        raise atomic.library_write_error(target, tmp)
    try:
        atomic.commit([(tmp, target)])
    except BaseException:
        atomic.discard(tmp)
        raise


def write_controls(stage_path: str, hairtype: str, controls: ArtistControls) -> str:
    """Authors ``controls`` on the HairType prim ``hairtype`` of the stage (see the module docstring);
    returns the line saying what changed. InputError (one line naming the file and the prim) where the
    prim is missing or no layer can take the edit; the files are then unchanged."""
    stage = Usd.Stage.Open(stage_path)
    if stage is None:
        raise InputError(f"{stage_path}: cannot open the stage")
    stage.Reload()  # the files as they are now (this process may hold the layers from before a write)
    prim = stage.GetPrimAtPath(hairtype)
    if not prim or prim.GetTypeName() != "HairType":
        raise InputError(f"{stage_path}: {hairtype}: no HairType prim there; the lobe controls are not written")
    current = _values(read_artist_controls(prim, Usd.TimeCode.Default()))
    wanted = _values(controls)
    changed = {k: v for k, v in wanted.items() if v[1] != current[k][1]}
    layer, path = _target(stage, prim)
    target = layer.realPath
    if not changed:
        return f"lobe controls of {hairtype} unchanged: nothing written"
    animated = sorted(n for n in changed if prim.GetAttribute(n) and prim.GetAttribute(n).GetNumTimeSamples() > 0)
    if animated:  # a default under time samples would not show at any time: refuse rather than write it
        raise InputError(f"{stage_path}: {hairtype}: {', '.join(animated)} animated (time samples); the lobe "
                         "controls are not written, nothing changed")
    if not _writable(layer):
        raise InputError(f"{target or layer.identifier}: cannot write the lobe controls of {hairtype}: "
                         "the file is not writable; nothing changed")
    copy = Sdf.Layer.CreateAnonymous(os.path.splitext(target)[1])
    copy.TransferContent(layer)
    spec = copy.GetPrimAtPath(path) or Sdf.CreatePrimInLayer(copy, path)
    schemas = spec.GetInfo("apiSchemas") if spec.HasInfo("apiSchemas") else Sdf.TokenListOp()
    if tokens.HAIR_LOBES_API not in schemas.GetAddedOrExplicitItems():
        if schemas.isExplicit:
            schemas.explicitItems = list(schemas.explicitItems) + [tokens.HAIR_LOBES_API]
        else:
            schemas.prependedItems = list(schemas.prependedItems) + [tokens.HAIR_LOBES_API]
        spec.SetInfo("apiSchemas", schemas)
    for name, (type_name, value) in changed.items():
        attr = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, type_name)
        attr.default = value
    _export(copy, target)
    names = ", ".join(sorted(n.replace("hairusd:", "") for n in changed))
    return f"wrote {len(changed)} lobe control(s) of {hairtype} into {target}: {names}"
