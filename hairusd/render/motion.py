"""Motion blur's setup: the shutter a frame is rendered with, and each hair prim's motion over it.

Sits between the scene filters and the delegate (render.frame.render_frame calls ``attach_motion``
once the view is known): the shutter comes from the view's camera (``shutter:open`` /
``shutter:close``, time codes relative to the frame), overridden by ``RenderOptions.shutter``
(``--shutter``) and switched off by ``RenderOptions.motion_blur`` (``--no-motion-blur``) or the
render settings' ``disableMotionBlur``. A zero shutter (USD's fallback, 0 and 0) leaves every prim
without motion: the frame renders at its instant, as without motion blur. Otherwise each prim that
moves within the shutter gets its motion keys from the stage reader (stage.reader.curve_motion_keys:
velocities and accelerations where authored, else the points' and the transform's time samples), and
the delegate hands them to the core (set_batch_motion, for any view: the camera's, a light's), which
draws each curve as copies at stratified shutter times.
The reference render (``--reference``) renders the frame's instant.
"""
from __future__ import annotations

import numpy as np

from hairusd.errors import Diagnostics, InputError
from hairusd.stage.reader import curve_motion_keys


def frame_shutter(scene, view, options) -> tuple[float, float]:
    """(open, close) in time codes relative to the frame, (0, 0) for none: the options' override,
    else the view's camera's; none where motion blur is switched off (options or render settings)."""
    if not options.motion_blur:
        return (0.0, 0.0)
    settings = next((s for s in scene.render_settings() if s.path == view.settings_path), None)
    if settings is not None and settings.disable_motion_blur:
        return (0.0, 0.0)
    if options.shutter is not None:
        return check_shutter(*options.shutter)
    camera = next((c for c in scene.cameras() if c.path == view.camera_path), None)
    if camera is None:  # the default framing camera has no shutter
        return (0.0, 0.0)
    return check_shutter(camera.shutter_open, camera.shutter_close, f"{scene.stage_path}: {camera.path}")


def check_shutter(open_: float, close: float, where: str = "--shutter") -> tuple[float, float]:
    """The shutter as given, refused (one line) where it closes before it opens or is not finite."""
    if not (abs(open_) < float("inf") and abs(close) < float("inf")) or close < open_:
        raise InputError(f"{where}: shutter open {open_:g}, close {close:g}: need finite OPEN <= CLOSE "
                         "(time codes relative to the frame)")
    return (float(open_), float(close))


def attach_motion(scene, view, options, diagnostics: Diagnostics) -> tuple[float, float]:
    """Fill each hair prim's motion fields for the frame's shutter (frame_shutter); returns the shutter.

    Prims that do not move within it, instanced prims (their instance transforms' motion is not read)
    and every prim under a zero shutter keep ``motion_times`` None and render at the frame's instant.
    """
    shutter = frame_shutter(scene, view, options)
    if shutter[1] <= shutter[0] or scene.time.IsDefault():
        return shutter
    for hair in scene.hair_prims():
        if hair.instance is not None or not hair.animated:
            continue
        keys = curve_motion_keys(scene.stage, hair, scene.time, shutter, diagnostics)
        if keys is not None:
            hair.motion_times, hair.motion_points, hair.motion_to_world = keys
    return shutter


def set_batch_motion(batch, hair, world_to_view, options) -> bool:
    """Hand a prim's motion keys to its core HairBatch for a view (world_to_view: the camera's, or a
    shadow map's light's, so that every tessellation of the batch blurs the same way), with the options'
    copy cap, step and budget. False (nothing set) where the prim has no motion, or its points are no
    longer those the keys were read for."""
    if hair.motion_times is None or hair.motion_points.shape[1] != hair.point_count:
        return False
    key_to_view = np.ascontiguousarray(hair.motion_to_world @ world_to_view)
    batch.set_motion(hair.motion_times, hair.motion_points, key_to_view, int(options.motion_max_copies),
                     float(options.motion_step_px), float(options.motion_budget))
    return True
