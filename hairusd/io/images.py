"""OpenEXR (half or float RGBA + AOVs, settings in the header) and sRGB PNG, written atomically.

EXR (OpenEXR's bindings): channels R G B A (premultiplied, linear), Z (depth,
float), hairId (uint), selfShadow (transmittance, half); the PNG beside it
(OpenImageIO) is straight-alpha sRGB for a quick look. Each file goes to a
temporary (``hairusd.io.atomic``) and the EXR and PNG of one frame are renamed
into place together; a failed write (a full disk) is one line naming the file.
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import errno
import os

import numpy as np
import OpenEXR
import OpenImageIO as oiio

from hairusd.errors import InputError, WriteError
from hairusd.io import atomic


def _check_folder(path: str) -> None:
    directory = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(directory):
        raise InputError(f"{path}: output folder {directory} does not exist")
    if not os.access(directory, os.W_OK):
        raise InputError(f"{path}: output folder is not writable")


@contextlib.contextmanager
def _temporaries(paths: list[str]):
    """Yields a temporary beside each path; all renamed onto their paths together when the block
    succeeds (a killed or failed write leaves none of them, or all), removed otherwise."""
    for path in paths:
        _check_folder(path)
    tmps = []
    try:
        for path in paths:
            tmps.append(atomic.temp_beside(path))
        yield tmps
        atomic.commit(list(zip(tmps, paths)))
    finally:
        for tmp in tmps:
            atomic.discard(tmp)


def _write_oiio_to(tmp: str, path: str, spec: oiio.ImageSpec, pixels: np.ndarray) -> None:
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise InputError(f"{path}: no image writer for this file type")
    if not out.open(tmp, spec):
        raise _oiio_error(path, tmp, out.geterror())
    ok = out.write_image(pixels)
    closed = out.close()  # the last rows and the end of the file are written here
    err = out.geterror()
    if not (ok and closed):
        raise _oiio_error(path, tmp, err)


def write_image(spec: oiio.ImageSpec, pixels: np.ndarray, path: str) -> None:
    """``pixels`` as ``spec`` describes them, in the format of ``path``'s extension (OpenImageIO),
    atomically (also the preview's screenshot); one line when the file cannot be written."""
    with _temporaries([path]) as tmps:
        _write_oiio_to(tmps[0], path, spec, pixels)


def _oiio_error(path: str, tmp: str, message: str) -> WriteError:
    """One line for an image library's failure: disk full where the file system is full, else the
    library's first line."""
    if atomic.out_of_space(os.path.dirname(os.path.abspath(path)), os.path.getsize(tmp) if os.path.exists(tmp) else 0):
        return WriteError(f"{path}: cannot write: {os.strerror(errno.ENOSPC)}")
    first = next((ln.strip() for ln in str(message).splitlines() if ln.strip()), "write failed")
    return WriteError(f"{path}: cannot write: {first}")


def _exr_parts(rgba: np.ndarray, depth: np.ndarray, hair_id: np.ndarray, transmittance: np.ndarray,
               half: bool = True, attributes: dict | None = None, display: tuple[int, int] | None = None,
               origin: tuple[int, int] = (0, 0)) -> tuple[dict, dict]:
    """The EXR's header and channels: each channel in its own type, prepared in one threaded pass of
    the core (OpenImageIO's per-channel conversion took 3x as long at 1080p)."""
    h, w = rgba.shape[:2]
    color = np.float16 if half else np.float32
    x0, y0 = origin
    dw, dh = display or (x0 + w, y0 + h)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "dataWindow": ((x0, y0), (x0 + w - 1, y0 + h - 1)), "displayWindow": ((0, 0), (dw - 1, dh - 1))}
    for key, value in (attributes or {}).items():
        header[key] = value if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)
    from hairusd import _core

    # one threaded pass in the core (numpy's transpose and casts run on one core)
    ch = _core.exr_channels(np.ascontiguousarray(rgba, np.float32), np.ascontiguousarray(depth, np.float32),
                            np.ascontiguousarray(hair_id, np.int32), np.ascontiguousarray(transmittance, np.float32),
                            half=half)
    planes = ch["rgba_planes"].view(color)  # (4, H, W), each plane contiguous
    channels = {name: planes[k] for k, name in enumerate("RGBA")}
    channels["Z"] = ch["depth"]  # inf (no surface), or anything not finite, as the largest float
    channels["hairId"] = ch["hair_id"]  # -1 (no hair) -> 0, id -> id + 1
    channels["selfShadow"] = ch["transmittance"].view(color)
    return header, channels


def _write_exr_to(tmp: str, path: str, header: dict, channels: dict) -> None:
    if OpenEXR.global_thread_count() == 0:  # compress the scanline blocks on every core (default: none)
        OpenEXR.set_global_thread_count(os.cpu_count() or 1)
    try:
        with OpenEXR.File(header, channels) as exr:
            exr.write(tmp)
    except Exception as exc:  # the bindings raise plain exceptions with the library's message
        raise _oiio_error(path, tmp, str(exc)) from None


def write_exr(path: str, rgba: np.ndarray, depth: np.ndarray, hair_id: np.ndarray, transmittance: np.ndarray,
              **exr_options) -> None:
    """Scanline EXR, zip: R G B A (half, or float with half=False), Z (float; inf where empty is
    written as the largest float), hairId (uint: 0 = no hair, else id + 1), selfShadow; options:
    half, attributes (header), display (size), origin (of the data window)."""
    write_images(path, None, rgba, depth, hair_id, transmittance, **exr_options)


def render_outputs(path: str) -> tuple[str | None, str]:
    """What ``-o`` names: ``OUT.exr`` is the EXR and its sRGB preview ``OUT.png`` beside it; ``OUT.png``
    is the PNG alone. Returns (EXR path or None, PNG path)."""
    stem, ext = os.path.splitext(path)
    if ext.lower() == ".exr":
        return path, stem + ".png"
    if ext.lower() == ".png":
        return None, path
    raise InputError(f"{path}: the output must be an .exr (written with a .png beside it) or a .png file")


def write_images(exr_path: str | None, png_path: str | None, rgba: np.ndarray, depth: np.ndarray,
                 hair_id: np.ndarray, transmittance: np.ndarray, **exr_options) -> list[str]:
    """The EXR and/or the sRGB PNG, each to a temporary, then both renamed into place together: a
    failed or killed render leaves neither (or, past the renames, both). Written at the same time:
    both libraries release the GIL while they compress, so the PNG's zlib runs on its own thread
    beside OpenEXR's (``tools/phase_bench.py --phase write``). Returns the paths written."""
    paths = [p for p in (exr_path, png_path) if p]
    with _temporaries(paths) as tmps:
        with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
            png = pool.submit(_write_oiio_to, tmps[-1], png_path, *_png_parts(rgba)) if png_path else None
            try:
                if exr_path:
                    _write_exr_to(tmps[0], exr_path, *_exr_parts(rgba, depth, hair_id, transmittance, **exr_options))
            finally:
                png_error = png.exception() if png else None
            if png_error is not None:
                raise png_error
    return paths


def write_exr_and_png(path: str, rgba: np.ndarray, depth: np.ndarray, hair_id: np.ndarray,
                      transmittance: np.ndarray, **exr_options) -> str:
    """The EXR at ``path`` and the sRGB PNG beside it (same stem); returns the PNG's path."""
    png_path = os.path.splitext(path)[0] + ".png"
    write_images(path, png_path, rgba, depth, hair_id, transmittance, **exr_options)
    return png_path


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _png_parts(rgba: np.ndarray) -> tuple[oiio.ImageSpec, np.ndarray]:
    """Straight-alpha 8-bit sRGB of premultiplied linear RGBA (the encoding runs in the core)."""
    from hairusd import _core

    pixels = _core.srgb8(np.ascontiguousarray(rgba, dtype=np.float32))
    h, w = rgba.shape[:2]
    spec = oiio.ImageSpec(w, h, 4, oiio.UINT8)
    spec.channelnames = ("R", "G", "B", "A")
    spec.alpha_channel = 3
    spec.attribute("oiio:UnassociatedAlpha", 1)  # already straight: OIIO would divide by alpha again
    spec.attribute("png:compressionLevel", 3)  # zlib 3: faster than the default 6, for a few more bytes
    # one row filter (Sub) instead of libpng's adaptive choice among all five for every row: about
    # half the encoding time, for a few per cent more bytes
    spec.attribute("png:filter", 16)
    return spec, pixels


def write_png(path: str, rgba: np.ndarray) -> None:
    """Straight-alpha 8-bit sRGB of premultiplied linear RGBA, atomically."""
    write_images(None, path, rgba, None, None, None)
