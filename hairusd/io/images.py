"""OpenEXR (half or float RGBA + AOVs, settings in the header) and sRGB PNG, written atomically.

OpenImageIO writes both: EXR channels R G B A (premultiplied, linear), Z
(depth, float), hairId (uint), selfShadow (transmittance, half); the PNG
beside it is straight-alpha sRGB for a quick look.
"""
from __future__ import annotations

import os
import tempfile

import numpy as np
import OpenImageIO as oiio

from hairusd.errors import InputError


def _atomic_target(path: str) -> tuple[str, str]:
    directory = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(directory):
        raise InputError(f"{path}: output folder {directory} does not exist")
    if not os.access(directory, os.W_OK):
        raise InputError(f"{path}: output folder is not writable")
    stem, ext = os.path.splitext(os.path.basename(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=ext, dir=directory)
    os.close(fd)
    return tmp, path


def _write(buf_spec: oiio.ImageSpec, pixels: np.ndarray, path: str) -> None:
    tmp, final = _atomic_target(path)
    try:
        out = oiio.ImageOutput.create(final)
        if out is None:
            raise InputError(f"{path}: no image writer for this file type")
        if not out.open(tmp, buf_spec):
            raise InputError(f"{path}: cannot write: {out.geterror()}")
        ok = out.write_image(pixels)
        err = out.geterror()
        out.close()
        if not ok:
            raise InputError(f"{path}: cannot write: {err}")
        os.replace(tmp, final)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_exr(path: str, rgba: np.ndarray, depth: np.ndarray, hair_id: np.ndarray, transmittance: np.ndarray,
              half: bool = True, attributes: dict | None = None, display: tuple[int, int] | None = None,
              origin: tuple[int, int] = (0, 0)) -> None:
    h, w = rgba.shape[:2]
    channels = np.concatenate([rgba, depth[..., None], hair_id[..., None].astype(np.float32),
                               transmittance[..., None]], axis=2).astype(np.float32)
    color = oiio.HALF if half else oiio.FLOAT
    spec = oiio.ImageSpec(w, h, 7, oiio.FLOAT)
    spec.channelnames = ("R", "G", "B", "A", "Z", "hairId", "selfShadow")
    spec.channelformats = (color, color, color, color, oiio.FLOAT, oiio.UINT, color)
    spec.alpha_channel = 3
    spec.z_channel = 4
    spec.x, spec.y = origin
    if display:
        spec.full_width, spec.full_height = display
        spec.full_x = spec.full_y = 0
    spec.attribute("compression", "zip")
    for key, value in (attributes or {}).items():
        spec.attribute(key, value if isinstance(value, (int, float)) else str(value))
    ids = np.where(hair_id < 0, 0, hair_id + 1).astype(np.float32)  # 0 = no hair, else id + 1
    channels[..., 5] = ids
    depth_clean = np.where(np.isfinite(depth), depth, np.float32(np.finfo(np.float32).max))
    channels[..., 4] = depth_clean
    _write(spec, np.ascontiguousarray(channels), path)


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def write_png(path: str, rgba: np.ndarray) -> None:
    alpha = rgba[..., 3:4]
    with np.errstate(divide="ignore", invalid="ignore"):
        straight = np.where(alpha > 0, rgba[..., :3] / np.maximum(alpha, 1e-12), 0.0)
    pixels = np.concatenate([srgb_encode(straight), np.clip(alpha, 0, 1)], axis=2)
    pixels = np.ascontiguousarray(np.round(pixels * 255.0).astype(np.uint8))
    h, w = rgba.shape[:2]
    spec = oiio.ImageSpec(w, h, 4, oiio.UINT8)
    spec.channelnames = ("R", "G", "B", "A")
    spec.alpha_channel = 3
    _write(spec, pixels, path)
