"""Command-line prim arguments checked against the stage: a wrong prim says what it is.

``--camera /World/key`` naming a light is not "not found": the prim is there, of another type.
"""
from __future__ import annotations

from pxr import Sdf, Usd, UsdGeom, UsdRender

from hairusd.errors import InputError


def _what(prim: Usd.Prim) -> str:
    kind = prim.GetTypeName()
    return f"a prim of type {kind}" if kind else "a typeless prim"


def check_prim_arg(stage: Usd.Stage, option: str, path: str | None, schema, kind: str) -> None:
    """Raise one line when `path` is not a prim of `schema` on the stage, saying what it is instead."""
    if not path:
        return
    if not Sdf.Path.IsValidPathString(path) or not Sdf.Path(path).IsAbsolutePath():
        raise InputError(f"{option} {path}: not an absolute prim path (e.g. /World/{kind})")
    prim = stage.GetPrimAtPath(path)
    if not prim:
        raise InputError(f"{option} {path}: no such prim in the stage")
    if not prim.IsA(schema):
        raise InputError(f"{option} {path}: is {_what(prim)}, not a {kind}")
    if not prim.IsActive():
        raise InputError(f"{option} {path}: the {kind} prim is deactivated")
    img = UsdGeom.Imageable(prim)
    if img and img.ComputeVisibility() == UsdGeom.Tokens.invisible:
        raise InputError(f"{option} {path}: the {kind} prim is invisible (it or a parent)")


def check_view_prims(stage: Usd.Stage, camera: str | None, settings: str | None) -> None:
    """--camera names a Camera prim and --settings a RenderSettings prim."""
    check_prim_arg(stage, "--camera", camera, UsdGeom.Camera, "Camera")
    check_prim_arg(stage, "--settings", settings, UsdRender.Settings, "RenderSettings")
