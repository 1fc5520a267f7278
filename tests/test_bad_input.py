"""Bad input through the CLI: each defect is one warning or error line naming the file and the prim,
never an internal error, a NaN pixel or usd-core's own lines on stderr.

Stages are written here (text layers, as a DCC or a hand edit would leave them) and run through
``cli.main`` in this process; ``capfd`` sees file descriptor 2, where usd-core prints when nothing
routes its diagnostics.
"""
from __future__ import annotations

import numpy as np
import pytest

import hairusd  # noqa: F401  (schema first)
from hairusd import cli
from pxr import Sdf, Usd, UsdGeom, Vt


VERTEX_WIDTHS = 'float[] widths = [{w}] (interpolation = "vertex")'


def curves_layer(counts=(4, 4), widths=VERTEX_WIDTHS, extra="",
                 points=None, xform="", prim="Hair", width=0.02):
    n = sum(counts)
    pts = points or ", ".join(f"({0.1 * c}, {0.25 * i}, 0)" for c, k in enumerate(counts) for i in range(k))
    w = widths.format(w=", ".join([f"{width}"] * n)) if widths else ""
    return f"""#usda 1.0
(
    defaultPrim = "World"
    metersPerUnit = 1
    upAxis = "Y"
)
def Xform "World"
{{
    def BasisCurves "{prim}"
    {{
        {xform}
        uniform token type = "linear"
        int[] curveVertexCounts = [{", ".join(map(str, counts))}]
        point3f[] points = [{pts}]
        {w}
        {extra}
    }}
}}
"""


def run(args, capfd):
    capfd.readouterr()
    rc = cli.main([str(a) for a in args])
    out = capfd.readouterr()
    return rc, out.out, out.err


def stderr_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.strip()]


def assert_only_hairusd_lines(err: str):
    """Every stderr line is hairusd's own: no usd-core line, no traceback, no NumPy warning."""
    foreign = [ln for ln in stderr_lines(err) if not ln.startswith("hairusd: ")]
    assert not foreign, foreign


def exr_pixels(path):
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    return buf.get_pixels(oiio.FLOAT)


# -- unknown interpolation ------------------------------------------------------------------------
@pytest.mark.parametrize("interp", ["bogus", "", "Vertex"])
@pytest.mark.parametrize("primvar", ["primvars:widths", "primvars:displayColor"])
@pytest.mark.parametrize("command", ["info", "render", "bake", "convert"])
def test_unknown_interpolation_skips_the_prim_with_one_line(tmp_path, capfd, interp, primvar, command):
    values = ", ".join(["0.02"] * 8) if primvar.endswith("widths") else "(1, 0, 0), (0, 1, 0)"
    kind = "float[]" if primvar.endswith("widths") else "color3f[]"
    path = tmp_path / "s.usda"
    path.write_text(curves_layer(widths="" if primvar.endswith("widths") else VERTEX_WIDTHS,
                                 extra=f'{kind} {primvar} = [{values}] (interpolation = "{interp}")'))
    args = {"info": ["info", path], "render": ["render", path, "-o", tmp_path / "o.exr", "--resolution", 32, 24],
            "bake": ["bake", path], "convert": ["convert", path, tmp_path / "c.usda"]}[command]
    rc, out, err = run(args, capfd)
    assert rc in (0, 2), err
    assert "internal error" not in err
    lines = [ln for ln in stderr_lines(err) if f"unknown interpolation '{interp}'" in ln]
    assert len(lines) == 1 and "/World/Hair" in lines[0] and str(path) in lines[0], err
    assert_only_hairusd_lines(err)


def test_unknown_interpolation_with_strict_is_an_error(tmp_path, capfd):
    path = tmp_path / "s.usda"
    path.write_text(curves_layer(widths='float[] primvars:widths = [{w}] (interpolation = "bogus")'))
    rc, _, err = run(["info", path, "--strict"], capfd)
    assert rc == 2 and "unknown interpolation 'bogus'" in err


# -- NaN / inf / huge display colours ----------------------------------------------------------------
@pytest.mark.parametrize("bad", ["nan", "inf", "1e38", "-inf"])
def test_nonfinite_display_color_is_clamped_and_warned(tmp_path, capfd, bad):
    path = tmp_path / "s.usda"
    path.write_text(curves_layer(extra=f'color3f[] primvars:displayColor = [({bad}, 0.5, 0.5), (0.2, 0.3, {bad})] '
                                       '(interpolation = "uniform")'))
    rc, _, err = run(["render", path, "-o", tmp_path / "o.exr", "--resolution", 64, 48, "--float"], capfd)
    assert rc == 0, err
    px = exr_pixels(tmp_path / "o.exr")
    assert np.isfinite(px).all()
    assert px[..., 3].sum() > 0  # the hair is still drawn
    assert px[..., :3].max() < 65504  # (a half EXR's largest finite value)
    warned = [ln for ln in stderr_lines(err) if "displayColor" in ln and "/World/Hair" in ln]
    assert len(warned) == 1 and "clamped" in warned[0]


def test_in_range_display_color_renders_unchanged(tmp_path, capfd):
    """The clamp only touches broken values: a colour within 0..1000 keeps its exact pixels."""
    from hairusd.defaults import MAX_DISPLAY_COLOR

    stage_a, stage_b = tmp_path / "a.usda", tmp_path / "b.usda"
    stage_a.write_text(curves_layer(extra='color3f[] primvars:displayColor = [(0.9, 0.5, 0.1)] '
                                          '(interpolation = "constant")'))
    stage_b.write_text(curves_layer(extra='color3f[] primvars:displayColor = [(0.9, 0.5, nan)] '
                                          '(interpolation = "constant")'))
    assert MAX_DISPLAY_COLOR >= 1.0
    run(["render", stage_a, "-o", tmp_path / "a.exr", "--resolution", 32, 24, "--float"], capfd)
    rc, _, err = run(["render", stage_b, "-o", tmp_path / "b.exr", "--resolution", 32, 24, "--float"], capfd)
    a, b = exr_pixels(tmp_path / "a.exr"), exr_pixels(tmp_path / "b.exr")
    assert np.array_equal(a[..., :2], b[..., :2])  # red and green as authored
    assert b[..., 2].max() <= a[..., 2].max()  # NaN blue became 0
    assert "displayColor" in err


def test_nonfinite_hairtype_color_is_clamped(tmp_path, capfd):
    path = tmp_path / "s.usda"
    path.write_text(curves_layer())
    stage = Usd.Stage.Open(str(path))
    prim = stage.GetPrimAtPath("/World/Hair")
    prim.ApplyAPI("HairAPI")
    ht = stage.DefinePrim("/World/Type", "HairType")
    ht.CreateAttribute("hairusd:color", Sdf.ValueTypeNames.Color3fArray).Set(
        Vt.Vec3fArray([(float("nan"), 1.0, float("inf"))]))
    prim.CreateRelationship("hairusd:hairTypes").SetTargets([Sdf.Path("/World/Type")])
    prim.GetAttribute("primvars:hairtype").Set(Vt.IntArray([0, 0]))
    stage.GetRootLayer().Save()
    rc, _, err = run(["render", path, "-o", tmp_path / "o.exr", "--resolution", 32, 24, "--float"], capfd)
    assert rc == 0, err
    px = exr_pixels(tmp_path / "o.exr")
    assert np.isfinite(px).all() and px[..., 3].sum() > 0
    assert "/World/Type" in err and "clamped" in err


# -- primvar indices out of range ---------------------------------------------------------------------
@pytest.mark.parametrize("command", ["info", "render"])
def test_out_of_range_primvar_indices_skip_the_prim(tmp_path, capfd, command):
    path = tmp_path / "s.usda"
    path.write_text(curves_layer(extra='color3f[] primvars:displayColor = [(1, 0, 0), (0, 1, 0)] '
                                       '(interpolation = "uniform")\n'
                                       '        int[] primvars:displayColor:indices = [0, 7]'))
    args = ["info", path] if command == "info" else ["render", path, "-o", tmp_path / "o.exr", "--resolution", 32, 24]
    rc, out, err = run(args, capfd)
    assert rc == 0, err
    lines = [ln for ln in stderr_lines(err) if "indices" in ln]
    assert len(lines) == 1 and "/World/Hair" in lines[0] and "0..7" in lines[0], err
    assert_only_hairusd_lines(err)  # usd-core's two-line warning is not printed
    if command == "info":
        assert "hair: 0 prims" in out


# -- type-mismatched attributes -------------------------------------------------------------------------
def test_string_points_skip_the_prim(tmp_path, capfd):
    path = tmp_path / "s.usda"
    text = curves_layer().replace("point3f[] points = [", 'string[] points = ["a", "b"]\n        float3[] ignored = [')
    path.write_text(text)
    rc, out, err = run(["info", path], capfd)
    assert rc in (0, 2), err
    assert "internal error" not in err
    assert_only_hairusd_lines(err)


# -- corrupt and truncated files -------------------------------------------------------------------------
MARK = (1234.5, 2345.5, 3456.5)  # the first point, to find the points array in the crate file


def crate_stage(tmp_path, n_curves=200):
    """A root text layer with its geometry in a crate sublayer, as the sample stages are."""
    geo = Sdf.Layer.CreateNew(str(tmp_path / "geo.usdc"))
    stage = Usd.Stage.Open(geo)
    curves = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    rng = np.random.default_rng(1)
    pts = rng.random((n_curves * 8, 3)).astype(np.float32)
    pts[0] = MARK
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([8] * n_curves))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.full(n_curves * 8, 0.01, np.float32)))
    curves.CreateTypeAttr("linear")
    geo.Save()
    root = tmp_path / "root.usda"
    root.write_text('#usda 1.0\n(\n    subLayers = [@./geo.usdc@]\n)\n')
    return root, tmp_path / "geo.usdc"


@pytest.mark.parametrize("command", ["validate", "info", "render", "bake"])
def test_truncated_sublayer_is_one_error_line(tmp_path, capfd, command):
    root, geo = crate_stage(tmp_path)
    data = geo.read_bytes()
    geo.write_bytes(data[: len(data) // 2])
    before = sorted(p.name for p in tmp_path.iterdir())
    args = {"validate": ["validate", root], "info": ["info", root],
            "render": ["render", root, "-o", tmp_path / "o.exr", "--resolution", 32, 24], "bake": ["bake", root]}[command]
    rc, _, err = run(args, capfd)
    assert rc == 2, err
    lines = stderr_lines(err)
    assert len(lines) == 1 and "sublayer ./geo.usdc could not be read" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_missing_sublayer_is_still_only_a_warning(tmp_path, capfd):
    """A sublayer that is not there (a deleted bake, say) keeps the stage readable, with usd-core's warning
    routed as one hairusd line."""
    root, geo = crate_stage(tmp_path)
    root.write_text('#usda 1.0\n(\n    subLayers = [@./geo.usdc@, @./gone.usdc@]\n)\n')
    rc, out, err = run(["info", root], capfd)
    assert rc == 0, err
    assert "hair: 1 prims" in out
    assert_only_hairusd_lines(err)
    assert any("usd-core:" in ln and "gone.usdc" in ln for ln in stderr_lines(err)), err


@pytest.mark.parametrize("command", ["info", "render", "bake", "convert"])
def test_corrupt_value_in_crate_is_one_error_line(tmp_path, capfd, command):
    """A crate file whose points array claims 2^40 elements: the file opens (crate values are read
    lazily) and usd-core raises only when the scene reads the points ("Zero-copy data range
    out-of-bounds"), which used to be an internal error."""
    import struct

    root, geo = crate_stage(tmp_path)
    data = bytearray(geo.read_bytes())
    at = data.find(struct.pack("<3f", *MARK))
    assert at > 8 and struct.unpack("<Q", data[at - 8:at])[0] == 1600  # the array's element count
    data[at - 8:at] = struct.pack("<Q", 1 << 40)
    geo.write_bytes(bytes(data))
    before = sorted(p.name for p in tmp_path.iterdir())
    args = {"info": ["info", root], "render": ["render", root, "-o", tmp_path / "o.exr", "--resolution", 32, 24],
            "bake": ["bake", root], "convert": ["convert", root, tmp_path / "c.usda"]}[command]
    rc, _, err = run(args, capfd)
    assert rc == 2, err
    lines = stderr_lines(err)
    assert len(lines) == 1 and "geo.usdc" in lines[0] and "/World/Hair" in lines[0], lines
    assert "out-of-bounds" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


# -- huge text-layer error messages -----------------------------------------------------------------------
def mismatched_array_layer(path, n):
    pts = ", ".join(f"({i * 0.001}, {i * 0.002}, 0.5)" for i in range(n))
    path.write_text(curves_layer(counts=(n,), widths="", points=pts).replace("point3f[] points", "int[] points"))


def test_type_mismatched_array_error_is_one_short_line(tmp_path, capfd):
    path = tmp_path / "s.usda"
    mismatched_array_layer(path, 300)  # usd-core's message for it: about 2 MB
    rc, _, err = run(["info", path], capfd)
    assert rc == 2
    lines = stderr_lines(err)
    assert len(lines) == 1 and len(lines[0]) < 500, [len(ln) for ln in lines]
    assert "Tuple nesting too deep" in lines[0]


def test_large_type_mismatched_text_layer_is_refused_within_the_memory_guard(tmp_path):
    """8,000 float3 tuples in an int[] (193 KB): usd-core's parser would take 34 s and 9 GB; the guard's
    child process runs out of its address-space budget and the stage is refused with one line."""
    import resource
    import subprocess
    import time

    from helpers import hairusd_script

    from hairusd.stage.layer_guard import GUARD_MIN_BYTES

    path = tmp_path / "s.usda"
    mismatched_array_layer(path, 8000)
    assert path.stat().st_size > GUARD_MIN_BYTES
    t0 = time.perf_counter()
    done = subprocess.run([*hairusd_script(), "info", str(path)], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    took = time.perf_counter() - t0
    assert done.returncode == 2, done.stderr[-2000:]
    lines = stderr_lines(done.stderr)
    assert len(lines) == 1 and "refused" in lines[0] and str(path) in lines[0]
    assert took < 30
    peak_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / (1 << 20)
    assert peak_gb < 3.0  # (the largest child of this test process so far: the guard's budget, 1 GiB, and Python)


def test_guard_passes_a_large_wellformed_text_layer(tmp_path, capfd):
    path = tmp_path / "s.usda"
    n = 4000
    pts = ", ".join(f"({i * 0.001}, {i * 0.002}, 0.5)" for i in range(n))
    path.write_text(curves_layer(counts=(n,), points=pts, widths=""))
    from hairusd.stage.layer_guard import GUARD_MIN_BYTES

    assert path.stat().st_size > GUARD_MIN_BYTES
    rc, out, err = run(["info", path], capfd)
    assert rc == 0, err
    assert f"{n} points" in out


# -- usd-core's diagnostics ---------------------------------------------------------------------------------
def test_usd_core_warnings_become_counted_hairusd_lines(capfd):
    """40 warnings from one place (as usd-core's "Invalid prim name", once per prim) are one line with a
    count; warnings from more places than MAX_LINES end in one line that counts the rest."""
    from hairusd.errors import Diagnostics
    from hairusd.usd_diagnostics import MAX_LINES, drain, routed
    from pxr import Tf

    diag = Diagnostics(echo=False)
    capfd.readouterr()
    with routed():
        for i in range(40):
            Tf.Warn(f"Invalid prim name 'bad name {i}'")
        drain(diag)
        for k in range(MAX_LINES + 2):  # distinct source lines: exec gives each its own line number
            exec("\n" * k + f"Tf.Warn('place {k}')", {"Tf": Tf})
        drain(diag)
    assert capfd.readouterr().err == ""  # nothing printed by usd-core itself
    assert diag.lines[0] == "warning: usd-core: Invalid prim name 'bad name 0' (40 times)"
    assert len(diag.lines) == 1 + MAX_LINES + 1
    assert diag.lines[-1].startswith("warning: usd-core: 2 more diagnostic(s) from 2 other place(s)")


def test_composition_cycle_warning_is_routed(tmp_path, capfd):
    a, b = tmp_path / "a.usda", tmp_path / "b.usda"
    a.write_text(curves_layer().replace('    upAxis = "Y"\n', '    upAxis = "Y"\n    subLayers = [@./b.usda@]\n'))
    b.write_text('#usda 1.0\n(\n    subLayers = [@./a.usda@]\n)\n')
    rc, out, err = run(["info", a], capfd)
    assert rc == 0, err
    assert_only_hairusd_lines(err)
    lines = [ln for ln in stderr_lines(err) if "usd-core:" in ln]
    assert 1 <= len(lines) <= 3, lines
    assert "hairusd: warning:" in lines[0]


def test_debug_leaves_usd_core_diagnostics_alone(tmp_path, capfd):
    root, geo = crate_stage(tmp_path)
    root.write_text('#usda 1.0\n(\n    subLayers = [@./geo.usdc@, @./gone.usdc@]\n)\n')
    rc, _, err = run(["--debug", "info", root], capfd)
    assert rc == 0
    assert any(not ln.startswith("hairusd: ") and "gone.usdc" in ln for ln in stderr_lines(err)), err


def test_routed_warnings_are_counted_in_info_json(tmp_path, capfd):
    import json

    root, geo = crate_stage(tmp_path)
    root.write_text('#usda 1.0\n(\n    subLayers = [@./geo.usdc@, @./gone.usdc@]\n)\n')
    rc, out, err = run(["info", root, "--json"], capfd)
    assert rc == 0
    warnings = json.loads(out)["warnings"]
    assert any("usd-core:" in w and "gone.usdc" in w for w in warnings), warnings


def test_one_line_cuts_long_text():
    from hairusd.usd_diagnostics import MAX_CHARS, one_line

    text = "a\nb " + "x" * 10_000
    cut = one_line(text)
    assert "\n" not in cut and len(cut) == MAX_CHARS and cut.endswith("...")
    assert one_line("short\ttext") == "short text"


# -- NaN points: no NumPy warnings ---------------------------------------------------------------------------
@pytest.mark.parametrize("options", [[], ["--reference"], ["--self-shadow", "skin"]])
def test_nan_points_print_no_numpy_warning(tmp_path, capfd, options):
    pts = ", ".join(["(nan, 0, 0)", "(0.1, 0.2, 0)", "(0.2, inf, 0)", "(0.3, 0.4, 0)"]
                    + [f"(0.5, {0.1 * i}, 0.1)" for i in range(4)])
    path = tmp_path / "s.usda"
    path.write_text(curves_layer(points=pts, xform='double3 xformOp:scale = (2, 2, 2)\n'
                                                   '        uniform token[] xformOpOrder = ["xformOp:scale"]'))
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc, _, err = run(["render", path, "-o", tmp_path / "o.exr", "--resolution", 32, 24, *options], capfd)
        assert rc == 0, err
        assert_only_hairusd_lines(err)
        rc, _, err = run(["bake", path], capfd)
        assert rc == 0, err
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]


def test_text_layer_with_bytes_that_are_not_utf8_is_one_error_line(tmp_path, capfd):
    """usd-core's parse error quotes the damaged bytes; its exception then cannot even be printed
    (a bare UnicodeDecodeError, exit 1)."""
    path = tmp_path / "s.usda"
    text = curves_layer().encode()
    at = text.index(b"int[] curveVertexCounts")
    path.write_bytes(text[:at] + b"\xae\xae\xae " + text[at:])
    rc, _, err = run(["info", path], capfd)
    assert rc == 2, err
    lines = stderr_lines(err)
    assert len(lines) == 1 and "not UTF-8" in lines[0] and str(path) in lines[0], lines


def test_converted_hair_file_with_nonfinite_colours_renders_finite_pixels(tmp_path, capfd):
    from hairusd.convert import cyhair

    rng = np.random.default_rng(3)
    counts = np.full(10, 6)
    pts = (rng.uniform(-1, 1, (10, 1, 3)) + np.linspace(0, 1, 6)[None, :, None] * [0, 0, 2.0]).reshape(-1, 3)
    colors = rng.uniform(0, 1, (60, 3)).astype(np.float32)
    colors[5] = (1e38, 3e38, 1e38)  # (NaN and inf are refused by convert itself)
    cyhair.write(str(tmp_path / "c.hair"), pts.astype(np.float32), counts, thickness=np.full(60, 0.05, np.float32),
                 colors=colors)
    rc, _, err = run(["convert", tmp_path / "c.hair", tmp_path / "c.usda"], capfd)
    assert rc == 0, err
    rc, _, err = run(["render", tmp_path / "c.usda", "-o", tmp_path / "o.exr", "--resolution", 48, 36, "--float"],
                     capfd)
    assert rc == 0, err
    px = exr_pixels(tmp_path / "o.exr")
    assert np.isfinite(px).all() and px[..., 3].sum() > 0
    assert [ln for ln in stderr_lines(err) if "displayColor" in ln and "clamped" in ln]


def test_native_writes_to_stderr_become_counted_hairusd_lines(capfd):
    """What C++ writes to fd 2 itself (Arch's "failed call to posix_madvise" on a damaged crate file) is
    re-issued as hairusd warnings, repeats that differ only in numbers counted; Python's own stderr
    lines still go straight out."""
    import os
    import sys

    from hairusd.errors import Diagnostics
    from hairusd.usd_diagnostics import drain, routed

    diag = Diagnostics(echo=False)
    capfd.readouterr()
    with routed():
        for i in range(3):
            os.write(2, f"failed call to posix_madvise({1000 + i}, 4096)ret=12, errno=25\n".encode())
        print("hairusd: warning: our own line", file=sys.stderr)
        drain(diag)
    err = capfd.readouterr().err
    assert err == "hairusd: warning: our own line\n"
    assert diag.lines == ["warning: native stderr: failed call to posix_madvise(1000, 4096)ret=12, errno=25 (3 times)"]
