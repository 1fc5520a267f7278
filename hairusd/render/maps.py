"""Texture maps of hairtype samples, looked up at each hair's root uv (seed: hairtype attributes).

OpenImageIO reads the MIP-mapped texture (every level, once per process and file version); the
lookups of all hairs at once are the C++ core's (``_core.texture_lookup``, bilinear, GIL released).
The level comes from how many hairs share the texture: each hair is one point sample of the map, so
detail finer than the spacing of the hairs' roots in texture space would alias. With ``T`` texels under
the hairs' uv range and ``n`` hairs, level ``0.5 log2(T / n)`` (never below 0) has about one texel per
hair; a fractional level blends the two levels beside it (trilinear).

USD's st has v up; the image's row 0 is its top, so a lookup reads row ``(1 - v) * height``. Wrap modes
come from the file's ``wrapmodes`` (maketx writes them), periodic where it has none (UsdUVTexture's
repeat).
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import numpy as np

from hairusd import _core

WRAP_CODES = {"black": 0, "clamp": 1, "periodic": 2, "mirror": 3}
_CACHE_SIZE = 32


@dataclass
class Texture:
    path: str
    levels: list[np.ndarray]  # (H, W, C) float32, level 0 first
    wrap: tuple[int, int]  # (s, t) codes of WRAP_CODES
    alpha_channel: int  # -1 when none

    @property
    def channels(self) -> int:
        return int(self.levels[0].shape[2])


_cache: dict[tuple, Texture | None] = {}
_reported: set[str] = set()


def report_once(message: str, diagnostics=None) -> None:
    """A map problem, once per process (and in the diagnostics when given)."""
    if message in _reported:
        return
    _reported.add(message)
    if diagnostics is not None:
        diagnostics.warn(message)
    else:
        print(f"hairusd: warning: {message}", file=sys.stderr)


def _wrap_modes(spec) -> tuple[int, int]:
    text = spec.getattribute("wrapmodes") or ""
    parts = [p.strip().lower() for p in str(text).split(",") if p.strip()]
    if len(parts) == 1:
        parts *= 2
    codes = [WRAP_CODES.get(p, WRAP_CODES["periodic"]) for p in parts[:2]]
    return (codes[0], codes[1]) if len(codes) == 2 else (WRAP_CODES["periodic"],) * 2


def load_texture(path: str, diagnostics=None) -> Texture | None:
    """Every MIP level of a texture as float32 (cached by path, size and mtime); None if unreadable."""
    try:
        st = os.stat(path)
    except OSError:
        report_once(f"texture '{path}' not found; the constant sample is used", diagnostics)
        return None
    key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)
    if key in _cache:
        return _cache[key]
    import OpenImageIO as oiio

    tex = None
    inp = oiio.ImageInput.open(path)
    if inp is None:
        report_once(f"texture '{path}' cannot be read ({oiio.geterror()}); the constant sample is used", diagnostics)
    else:
        try:
            levels, level = [], 0
            spec0 = inp.spec()
            while inp.seek_subimage(0, level):
                spec = inp.spec()
                pixels = inp.read_image(0, level, 0, spec.nchannels, "float")
                if pixels is None:
                    break
                pixels = np.asarray(pixels, np.float32).reshape(spec.height, spec.width, spec.nchannels)
                levels.append(np.ascontiguousarray(pixels))
                level += 1
            if levels:
                tex = Texture(path, levels, _wrap_modes(spec0), int(spec0.alpha_channel))
            else:
                report_once(f"texture '{path}' has no readable pixels; the constant sample is used", diagnostics)
        finally:
            inp.close()
    if len(_cache) >= _CACHE_SIZE:
        _cache.pop(next(iter(_cache)))
    _cache[key] = tex
    return tex


def mip_level(tex: Texture, uv: np.ndarray) -> float:
    """The level with about one texel per hair over the hairs' uv range (0 when hairs outnumber texels)."""
    h, w = tex.levels[0].shape[:2]
    # every uv finite, the common case: no per-row mask and no copy
    good = uv if np.isfinite(uv).all() else uv[np.isfinite(uv).all(axis=1)]
    n = len(good)
    if n == 0:
        return 0.0
    span_u = max(float(np.ptp(good[:, 0])), 1.0 / w)
    span_v = max(float(np.ptp(good[:, 1])), 1.0 / h)
    texels = w * h * min(span_u, 1.0) * min(span_v, 1.0)
    level = 0.5 * np.log2(max(texels / n, 1.0))
    return float(min(level, len(tex.levels) - 1))


def lookup(tex: Texture, uv: np.ndarray, level: float, first: int, count: int,
           fallback: np.ndarray) -> np.ndarray:
    """(n, count) values of channels [first, first + count) at uv, trilinear across MIP levels."""
    uv = np.ascontiguousarray(uv, np.float32).reshape(-1, 2)
    fb = [float(v) for v in np.broadcast_to(np.asarray(fallback, np.float32), (count,))]
    ws, wt = tex.wrap
    l0 = int(np.floor(level))
    frac = level - l0
    out = _core.texture_lookup(tex.levels[l0], uv, ws, wt, first, count, fb)
    if frac > 1e-3 and l0 + 1 < len(tex.levels):
        out2 = _core.texture_lookup(tex.levels[l0 + 1], uv, ws, wt, first, count, fb)
        out = out * np.float32(1.0 - frac) + out2 * np.float32(frac)
    return out


def lookup_rows(tex: Texture, uv_all: np.ndarray, rows: np.ndarray, level: float, first: int, fallback,
                out: np.ndarray, sample: int) -> None:
    """``lookup`` of the curves ``rows`` at their uv (uv_all (C, 2)), written in place into
    out[rows, sample, :] (out (C, S, count) float32), bit for bit the same values, without the gather
    of the rows' uv, the two levels' arrays, their blend and the scatter (about 70 MB of fresh pages
    for 1M hairs, which cost more than the lookups)."""
    count = out.shape[2]
    fb = [float(v) for v in np.broadcast_to(np.asarray(fallback, np.float32), (count,))]
    ws, wt = tex.wrap
    l0 = int(np.floor(level))
    frac = level - l0
    hi = tex.levels[l0 + 1] if frac > 1e-3 and l0 + 1 < len(tex.levels) else None
    _core.texture_lookup_rows(tex.levels[l0], hi, float(frac), np.ascontiguousarray(uv_all, np.float32),
                              np.ascontiguousarray(rows, np.int64), out, sample, ws, wt, first, fb)


def color_lookup(tex: Texture, uv: np.ndarray, level: float, fallback) -> np.ndarray:
    """(n, 3) RGB; grey (one-channel) maps give grey."""
    return lookup(tex, uv, level, 0, 3, fallback)


def opacity_lookup(tex: Texture, uv: np.ndarray, level: float, fallback: float) -> np.ndarray:
    """(n,) the map's alpha channel where it has one, else its first channel."""
    channel = tex.alpha_channel if tex.alpha_channel >= 0 else 0
    return lookup(tex, uv, level, channel, 1, [fallback])[:, 0]
