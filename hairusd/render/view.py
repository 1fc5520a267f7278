"""The view of a render: camera, resolution and projection from the stage and the command line.

Sprim side of the delegate. Implements what usd-core's Python lacks
(CameraUtil, UsdRender.ComputeSpec): aperture conform policies, pixel aspect,
data windows, aperture offsets, orthographic cameras, clipping range. Produces
the projection the core uses: pixel = (cx + sx X/D, cy - sy Y/D), D = -Z.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hairusd import _core
from hairusd.errors import Diagnostics, InputError
from hairusd.prims import CameraPrim, RenderProductRecord, RenderSettingsRecord

FALLBACK_APERTURE = (20.955, 15.2908)
APERTURE_UNIT = 0.1  # apertures and focal lengths are in tenths of a scene unit
DEFAULT_RESOLUTION = (640, 480)


@dataclass
class View:
    width: int
    height: int
    world_to_camera: np.ndarray  # (4, 4) float64, row vectors
    sx: float
    sy: float
    cx: float
    cy: float
    ortho: bool
    near: float
    far: float
    camera_path: str
    settings_path: str | None = None
    product_name: str | None = None
    data_window: tuple[int, int, int, int] | None = None  # x0, y0, x1, y1 in pixels (exclusive end)
    pixel_aspect_ratio: float = 1.0

    def core_params(self) -> _core.View:
        """The projection as the core's projecting calls take it (tessellate, the scene filters)."""
        return _core.View(width=self.width, height=self.height, sx=self.sx, sy=self.sy, cx=self.cx, cy=self.cy,
                          ortho=self.ortho, near=self.near, far=self.far)

    def project(self, world_points: np.ndarray) -> np.ndarray:
        """(N, 3) world -> (N, 3) pixel x, pixel y, depth (vectorised; for meshes and tests)."""
        p = np.asarray(world_points, np.float64)
        cam = p @ self.world_to_camera[:3, :3] + self.world_to_camera[3, :3]
        depth = -cam[:, 2]
        d = np.ones_like(depth) if self.ortho else depth
        with np.errstate(divide="ignore", invalid="ignore"):
            x = self.cx + self.sx * cam[:, 0] / d
            y = self.cy - self.sy * cam[:, 1] / d
        return np.stack([x, y, depth], axis=1)


def conform_aperture(h: float, v: float, image_aspect: float, policy: str) -> tuple[float, float]:
    """Apply UsdRender's aspectRatioConformPolicy to the apertures (image_aspect = W * par / H)."""
    aperture_aspect = h / v
    if policy == "adjustApertureWidth":
        return v * image_aspect, v
    if policy == "adjustApertureHeight":
        return h, h / image_aspect
    if policy == "cropAperture":
        return (v * image_aspect, v) if aperture_aspect > image_aspect else (h, h / image_aspect)
    if policy == "adjustPixelAspectRatio":
        return h, v
    # expandAperture (the fallback)
    return (v * image_aspect, v) if aperture_aspect < image_aspect else (h, h / image_aspect)


def _pick_settings(settings: list[RenderSettingsRecord], path: str | None) -> RenderSettingsRecord | None:
    if path:
        for s in settings:
            if s.path == path:
                return s
        raise InputError(f"render settings prim {path} not found in the stage")
    return settings[0] if settings else None


def resolve_view(cameras: list[CameraPrim], settings: list[RenderSettingsRecord], diagnostics: Diagnostics,
                 camera_path: str | None = None, settings_path: str | None = None,
                 resolution: tuple[int, int] | None = None, frame_bounds: np.ndarray | None = None) -> View:
    """The view from the stage's render settings/product and camera, with command-line overrides."""
    rs = _pick_settings(settings, settings_path)
    product: RenderProductRecord | None = rs.products[0] if rs and rs.products else None
    cam_path = camera_path or (product.camera if product and product.camera else None) or (rs.camera if rs else None)
    cams = {c.path: c for c in cameras}
    if cam_path:
        if cam_path not in cams:
            raise InputError(f"camera {cam_path} not found in the stage")
        cam = cams[cam_path]
    elif cameras:
        cam = cameras[0]
    else:
        cam = _framing_camera(frame_bounds)
        diagnostics.warn("the stage has no camera: framing all hair with a default camera")
    res = resolution or (product.resolution if product and product.resolution else None) or \
        (rs.resolution if rs else DEFAULT_RESOLUTION)
    width, height = int(res[0]), int(res[1])
    if width < 1 or height < 1:
        raise InputError(f"resolution {width}x{height}: must be at least 1x1")
    if width * height > 400_000_000:
        raise InputError(f"resolution {width}x{height} would not fit in memory (over 400 Mpixels)")
    par = (product.pixel_aspect_ratio if product and product.pixel_aspect_ratio else None) or \
        (rs.pixel_aspect_ratio if rs else 1.0)
    policy = (product.aspect_ratio_conform_policy if product and product.aspect_ratio_conform_policy else None) or \
        (rs.aspect_ratio_conform_policy if rs else "expandAperture")
    dw = (product.data_window_ndc if product and product.data_window_ndc else None) or \
        (rs.data_window_ndc if rs else (0.0, 0.0, 1.0, 1.0))
    h, v = cam.horizontal_aperture, cam.vertical_aperture
    if not (h > 0 and v > 0) or not np.isfinite([h, v]).all():
        diagnostics.warn(f"camera {cam.path}: aperture {h:g}x{v:g} is not positive; using the USD fallback "
                         f"{FALLBACK_APERTURE[0]}x{FALLBACK_APERTURE[1]}")
        h, v = FALLBACK_APERTURE
    par = par if par and par > 0 else 1.0
    image_aspect = width * par / height
    h, v = conform_aperture(h, v, image_aspect, policy)
    if policy == "adjustPixelAspectRatio":
        par = (h / v) / (width / height)
    ho, vo = cam.horizontal_aperture_offset, cam.vertical_aperture_offset
    focal = cam.focal_length
    ortho = cam.projection == "orthographic"
    if not ortho and not focal > 0:
        diagnostics.warn(f"camera {cam.path}: focal length {focal:g} is not positive; using 50")
        focal = 50.0
    if ortho:
        sx, sy = width / (h * APERTURE_UNIT), height / (v * APERTURE_UNIT)
    else:
        sx, sy = focal * width / h, focal * height / v
    cx = width / 2.0 - ho * width / h
    cy = height / 2.0 + vo * height / v
    near, far = cam.clipping_range
    near = max(float(near), 1e-6) if not ortho else float(near)
    window = None
    x0, y0, x1, y1 = dw
    if (x0, y0, x1, y1) != (0.0, 0.0, 1.0, 1.0):
        px0, px1 = int(np.floor(width * x0)), int(np.ceil(width * x1))
        py0, py1 = int(np.floor(height * (1.0 - y1))), int(np.ceil(height * (1.0 - y0)))
        px0, py0 = max(0, px0), max(0, py0)
        px1, py1 = min(width, px1), min(height, py1)
        if px1 <= px0 or py1 <= py0:
            raise InputError(f"dataWindowNDC {tuple(dw)} selects no pixels")
        window = (px0, py0, px1, py1)
    return View(width=width, height=height, world_to_camera=np.linalg.inv(cam.to_world), sx=sx, sy=sy,
                cx=cx, cy=cy, ortho=ortho, near=near, far=float(far), camera_path=cam.path,
                settings_path=rs.path if rs else None,
                product_name=product.product_name if product and product.product_name else None,
                data_window=window, pixel_aspect_ratio=par)


def _framing_camera(bounds: np.ndarray | None) -> CameraPrim:
    """A perspective camera on +Z looking at the centre of the bounds."""
    if bounds is None or not np.isfinite(bounds).all():
        bounds = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    centre = bounds.mean(axis=0)
    radius = max(float(np.linalg.norm(bounds[1] - bounds[0])) / 2.0, 1e-6)
    distance = radius / np.tan(np.radians(20.0)) + radius
    to_world = np.eye(4)
    to_world[3, :3] = centre + np.array([0.0, 0.0, distance])
    return CameraPrim(path="(default framing camera)", to_world=to_world, projection="perspective",
                      focal_length=50.0, horizontal_aperture=36.0, vertical_aperture=24.0,
                      clipping_range=(distance * 1e-3, distance * 10 + radius * 10))
