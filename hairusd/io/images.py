"""OpenEXR (half or float RGBA + AOVs, settings in the header) and sRGB PNG, written atomically.

EXR (OpenEXR's bindings): channels R G B A (premultiplied, linear), Z (depth,
float), hairId (uint), selfShadow (transmittance, half); the PNG beside it
(OpenImageIO) is straight-alpha sRGB for a quick look.
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import os
import tempfile

import numpy as np
import OpenEXR
import OpenImageIO as oiio

from hairusd.errors import InputError


# the process's umask, read once at import (os.umask can only be read by setting it): images get the
# permissions any new file would, not mkstemp's owner-only 0600
_UMASK = os.umask(0o022)
os.umask(_UMASK)


@contextlib.contextmanager
def _atomic_file(path: str):
    """Yields a temporary path beside `path`; renamed onto it when the block succeeds, removed otherwise."""
    directory = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(directory):
        raise InputError(f"{path}: output folder {directory} does not exist")
    if not os.access(directory, os.W_OK):
        raise InputError(f"{path}: output folder is not writable")
    stem, ext = os.path.splitext(os.path.basename(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=ext, dir=directory)
    os.close(fd)
    try:
        yield tmp
        try:
            os.chmod(tmp, 0o666 & ~_UMASK)
            os.replace(tmp, path)
        except OSError as exc:  # e.g. a folder of that name: one clear line, and nothing left behind
            raise InputError(f"{path}: cannot write: {exc.strerror}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_image(buf_spec: oiio.ImageSpec, pixels: np.ndarray, path: str) -> None:
    """``pixels`` as ``buf_spec`` describes them, in the format of ``path``'s extension (OpenImageIO),
    written atomically; InputError with one line when the file cannot be written."""
    with _atomic_file(path) as tmp:
        out = oiio.ImageOutput.create(path)
        if out is None:
            raise InputError(f"{path}: no image writer for this file type")
        if not out.open(tmp, buf_spec):
            raise InputError(f"{path}: cannot write: {out.geterror()}")
        ok = out.write_image(pixels)
        err = out.geterror()
        out.close()
        if not ok:
            raise InputError(f"{path}: cannot write: {err}")


def write_exr(path: str, rgba: np.ndarray, depth: np.ndarray, hair_id: np.ndarray, transmittance: np.ndarray,
              half: bool = True, attributes: dict | None = None, display: tuple[int, int] | None = None,
              origin: tuple[int, int] = (0, 0)) -> None:
    """Scanline EXR, zip: R G B A (half, or float with half=False), Z (float; inf where empty is
    written as the largest float), hairId (uint: 0 = no hair, else id + 1), selfShadow.

    Written with the OpenEXR bindings: each channel goes in its own type, prepared in one threaded
    pass of the core (OpenImageIO's per-channel conversion took 3x as long at 1080p)."""
    h, w = rgba.shape[:2]
    color = np.float16 if half else np.float32
    x0, y0 = origin
    dw, dh = display or (x0 + w, y0 + h)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "dataWindow": ((x0, y0), (x0 + w - 1, y0 + h - 1)), "displayWindow": ((0, 0), (dw - 1, dh - 1))}
    for key, value in (attributes or {}).items():
        header[key] = value if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)
    from hairusd import _core

    # one threaded pass in the core (numpy's transpose and casts: 0.25 s on one core at 3840x2160)
    ch = _core.exr_channels(np.ascontiguousarray(rgba, np.float32), np.ascontiguousarray(depth, np.float32),
                            np.ascontiguousarray(hair_id, np.int32), np.ascontiguousarray(transmittance, np.float32),
                            half=half)
    planes = ch["rgba_planes"].view(color)  # (4, H, W), each plane contiguous
    channels = {name: planes[k] for k, name in enumerate("RGBA")}
    channels["Z"] = ch["depth"]  # inf (no surface), or anything not finite, as the largest float
    channels["hairId"] = ch["hair_id"]  # -1 (no hair) -> 0, id -> id + 1
    channels["selfShadow"] = ch["transmittance"].view(color)
    if OpenEXR.global_thread_count() == 0:  # compress the scanline blocks on every core (default: none)
        OpenEXR.set_global_thread_count(os.cpu_count() or 1)
    with _atomic_file(path) as tmp:
        try:
            with OpenEXR.File(header, channels) as exr:
                exr.write(tmp)
        except Exception as exc:  # the bindings raise plain exceptions with the library's message
            raise InputError(f"{path}: cannot write: {exc}") from None


def write_exr_and_png(path: str, rgba: np.ndarray, depth: np.ndarray, hair_id: np.ndarray,
                      transmittance: np.ndarray, **exr_options) -> str:
    """The EXR at ``path`` and the sRGB PNG beside it (same stem), written at the same time: both
    libraries release the GIL while they compress, so the PNG's zlib runs on its own thread beside
    OpenEXR's (``tools/phase_bench.py --phase write``). Returns the PNG's path; an error of either is
    raised once both are done."""
    png_path = os.path.splitext(path)[0] + ".png"
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        png = pool.submit(write_png, png_path, rgba)
        try:
            write_exr(path, rgba, depth, hair_id, transmittance, **exr_options)
        finally:
            png_error = png.exception()
        if png_error is not None:
            raise png_error
    return png_path


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def write_png(path: str, rgba: np.ndarray) -> None:
    """Straight-alpha 8-bit sRGB of premultiplied linear RGBA (the encoding runs in the core)."""
    from hairusd import _core

    pixels = _core.srgb8(np.ascontiguousarray(rgba, dtype=np.float32))
    h, w = rgba.shape[:2]
    spec = oiio.ImageSpec(w, h, 4, oiio.UINT8)
    spec.channelnames = ("R", "G", "B", "A")
    spec.alpha_channel = 3
    spec.attribute("oiio:UnassociatedAlpha", 1)  # already straight: OIIO would divide by alpha again
    spec.attribute("png:compressionLevel", 3)  # zlib 3: 25% faster than 6 for 3% more bytes
    # one row filter (Sub) instead of libpng's adaptive choice among all five for every row: the PNG
    # of a 3840x2160 frame in 0.21 s instead of 0.42, for 5% more bytes
    spec.attribute("png:filter", 16)
    write_image(spec, pixels, path)
