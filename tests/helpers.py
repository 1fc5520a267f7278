"""Shared test helpers: where the test data lives (tests/data, in the repository), running the CLI."""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

import hairusd  # noqa: F401  registers the schema before any test opens a stage

REPO = Path(__file__).resolve().parents[1]
TESTDATA = REPO / "tests" / "data"  # third-party files, each folder's origin and licence in its README.md
TESTDATA_STAGES = sorted(TESTDATA.glob("*/*.usd*"))
if not TESTDATA_STAGES:  # part of the repository: a checkout without it is broken, not a reason to skip
    raise RuntimeError(f"no test data stages under {TESTDATA}: the checkout is incomplete")


@pytest.fixture
def testdata():
    """The test data folder (tests/data)."""
    return TESTDATA


def one_line(text: str) -> str:
    """The one non-blank line of a command's output (failing the test if there are more)."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, text
    return lines[0]


def run_here(args, capsys):
    """Run the CLI in this process: (exit code, stdout, stderr)."""
    from hairusd import cli

    capsys.readouterr()
    try:
        rc = cli.main([str(a) for a in args])
    except SystemExit as exc:
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def hairusd_script() -> list[str]:
    """The installed `hairusd` console script (the one beside this interpreter first)."""
    beside = Path(sys.executable).parent / "hairusd"
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("hairusd")
    if found is None:
        pytest.skip("the hairusd console script is not installed")
    return [found]


# --- the core's typed tessellation inputs, from the plain values the tests write -------------------

_BATCH_PRIMVARS = ("widths", "color", "opacity", "normals")


def core_view(view):
    """A _core.View from a dict (width, height, sx, sy, cx, cy, ortho, near, far), or the View itself."""
    from hairusd import _core

    return _core.View(**view) if isinstance(view, dict) else view


def core_lights(lights):
    """_core.Light records from dicts (kind, direction, position, radiance, area; the rest lights.py's
    SAMPLE_DEFAULTS unless given)."""
    from hairusd import _core
    from hairusd.render.lights import SAMPLE_DEFAULTS

    return [li if isinstance(li, _core.Light) else _core.Light(**{**SAMPLE_DEFAULTS, **li}) for li in lights]


def hair_batch(points, counts, type_=0, basis=0, wrap=0, to_camera=None, shading=(0.8, 0.3, 60.0, 1, 1, 1, 1),
               base_color=(0.5, 0.5, 0.5), **kw):
    """A _core.HairBatch with the given arrays: widths/color/opacity/normals (+ ``*_interp``), ss_normal,
    ss_depth, ss_scale, curve_shading, strand_color, strand_opacity, hairtype_row/_shading/_color/_opacity,
    curve_weight, curve_width_scale, width_scale, fallback_width, id_base. ``shading``: kd, ks, exponent,
    specular rgb, density."""
    from hairusd import _core

    to_camera = np.eye(4) if to_camera is None else to_camera
    batch = _core.HairBatch(np.ascontiguousarray(points, np.float32).reshape(-1, 3),
                            np.ascontiguousarray(counts, np.int32), type_, basis, wrap,
                            np.ascontiguousarray(to_camera, np.float64))
    kd, ks, exponent, sr, sg, sb, density = shading
    batch.set_shading(_core.HairShading(diffuse=kd, specular=ks, exponent=exponent, specular_color=(sr, sg, sb),
                                        shadow_density=density, base_color=base_color))
    for name in _BATCH_PRIMVARS:
        values, interp = kw.pop(name, None), kw.pop(f"{name}_interp", 0)
        if values is not None:
            getattr(batch, f"set_{name}")(np.ascontiguousarray(values, np.float32), interp)
    normal, depth, scale = kw.pop("ss_normal", None), kw.pop("ss_depth", None), kw.pop("ss_scale", 1.0)
    if normal is not None or depth is not None:
        batch.set_self_shadow(normal, depth, scale)
    if kw.get("curve_shading") is not None:
        batch.set_curve_shading(kw.pop("curve_shading"))
    if kw.get("strand_color") is not None or kw.get("strand_opacity") is not None:
        batch.set_strands(kw.pop("strand_color", None), kw.pop("strand_opacity", None))
    if kw.get("hairtype_row") is not None:
        batch.set_hairtypes(kw.pop("hairtype_row"), kw.pop("hairtype_shading"), kw.pop("hairtype_color", None),
                            kw.pop("hairtype_opacity", None))
    if kw.get("curve_weight") is not None or kw.get("curve_width_scale") is not None:
        batch.set_curve_weights(kw.pop("curve_weight", None), kw.pop("curve_width_scale", None))
    for name in ("width_scale", "fallback_width", "id_base"):
        if name in kw:
            setattr(batch, name, kw.pop(name))
    unknown = {k: v for k, v in kw.items() if v is not None}
    if unknown:
        raise TypeError(f"hair_batch: unknown arguments {sorted(unknown)}")
    return batch


def tess_options(**kw):
    """_core.TessellateOptions: the render's defaults (RenderOptions) but where given."""
    from hairusd import _core
    from hairusd.render.delegate import RenderOptions

    d = RenderOptions()
    return _core.TessellateOptions(tolerance_px=kw.get("tolerance_px", d.tolerance_px),
                                   max_piece_px=kw.get("max_piece_px", d.max_piece_px),
                                   min_width_px=kw.get("min_width_px", d.min_width_px),
                                   adaptive=kw.get("adaptive", d.adaptive),
                                   fixed_subdivisions=kw.get("fixed_subdivisions", d.fixed_subdivisions))


_OPTIONS = ("tolerance_px", "max_piece_px", "min_width_px", "adaptive", "fixed_subdivisions")


def tessellate(ribbons, points, counts, type_, basis, wrap, to_camera, view, lights, shadow_volume=None,
               occluder=None, **kw):
    """_core.tessellate of one batch (hair_batch's arguments, and tess_options')."""
    from hairusd import _core

    options = tess_options(**{k: kw.pop(k) for k in _OPTIONS if k in kw})
    batch = hair_batch(points, counts, type_, basis, wrap, to_camera, **kw)
    return _core.tessellate(ribbons, batch, core_view(view), core_lights(lights), options,
                            shadow_volume=shadow_volume, occluder=occluder)
