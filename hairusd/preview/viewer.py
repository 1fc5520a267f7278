"""The pyvista window: one polyline dataset for all hair, skin meshes, text, light and depth controls.

Two hair actors share the gathered points: the self-shadow view (every drawn hair as one polyline
cell array, coloured per point by the transmittance towards the key light) and the depth-range view
(2-point segments of the parts whose depth is in [low, high], coloured cyan 0 -> red 1), rebuilt
when the range changes. Hair is drawn unlit with the colours as given, one pixel wide, so a
screenshot's pixels are the model's values.

Interactive controls: sliders for the light's azimuth and elevation (about the stage's up axis) and
for the depth range; keys: m (self-shadow / depth mode), arrows (turn the light by 10 degrees),
r (reset the camera), q (quit).
"""
from __future__ import annotations

import math
import time

import numpy as np

from hairusd.preview import backend
from hairusd.preview.colors import attenuation, clip_segments, depth_rgb8, linear_to_srgb8, segment_starts
from hairusd.preview.data import (
    DEFAULT_SEGMENT_BUDGET,
    SOFTWARE_SEGMENT_BUDGET,
    HairBuffers,
    bounds_of,
    gather_hair,
    gather_meshes,
    key_light,
)
from hairusd.render.view import View

BACKGROUND = (0.09, 0.10, 0.13)
TEXT_COLOR = (0.92, 0.92, 0.92)
TEXT_BOX_OPACITY = 0.75  # the overlays' background box: hair shows faintly through, text stays legible
DEFAULT_SIZE = (1280, 720)
ALWAYS_UPDATE_SEGMENTS = 600_000  # below this, sliders update while dragging, above on release
DEFAULT_KEY_CAMERA = np.array([0.35, 0.6, 1.0]) / np.linalg.norm([0.35, 0.6, 1.0])  # as the renderer's


def _boxed(text_actor) -> None:
    """Draws a text overlay on a box of the background colour, so that hair behind it cannot hide it."""
    prop = text_actor.GetTextProperty()
    prop.SetBackgroundColor(*BACKGROUND)
    prop.SetBackgroundOpacity(TEXT_BOX_OPACITY)


def up_frame(up_axis: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, front) world axes for the light's azimuth/elevation: Y up -> front +Z, Z up -> front -Y."""
    if str(up_axis).upper() == "Z":
        return np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0, -1.0, 0])
    return np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0])


def light_from_angles(azimuth: float, elevation: float, up_axis: str) -> np.ndarray:
    right, up, front = up_frame(up_axis)
    a, e = math.radians(azimuth), math.radians(elevation)
    d = math.cos(e) * math.sin(a) * right + math.sin(e) * up + math.cos(e) * math.cos(a) * front
    return d / np.linalg.norm(d)


FRONT_LIT_DEGREES = 35.0  # a key light this close to the view lights what the camera sees: little shadow shows


def front_lit_note(light: np.ndarray, view_direction: np.ndarray) -> str | None:
    """A note when the light comes from near the camera: the hair the camera sees faces the light, so
    its self-shadowing is nearly white, and the shadowed side is out of view."""
    towards_camera = -np.asarray(view_direction, np.float64)
    cos = float(np.dot(light, towards_camera) / (np.linalg.norm(light) * np.linalg.norm(towards_camera)))
    angle = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    if angle >= FRONT_LIT_DEGREES:
        return None
    return (f"the key light is {angle:.0f} deg from the view: the hair in view faces it, so little self-shadow "
            "shows; turn the light (sliders, arrow keys, or --light AZIMUTH ELEVATION)")


def angles_from_light(light: np.ndarray, up_axis: str) -> tuple[float, float]:
    right, up, front = up_frame(up_axis)
    L = np.asarray(light, np.float64) / np.linalg.norm(light)
    el = math.degrees(math.asin(max(-1.0, min(1.0, float(L @ up)))))
    az = math.degrees(math.atan2(float(L @ right), float(L @ front)))
    return az, el


def apply_view(camera, view: View, centre: np.ndarray | None) -> None:
    """Sets a VTK camera to a resolved stage view (position, orientation, field of view, offsets)."""
    c2w = np.linalg.inv(view.world_to_camera)
    pos = c2w[3, :3]
    fwd = -c2w[2, :3] / np.linalg.norm(c2w[2, :3])
    up = c2w[1, :3] / np.linalg.norm(c2w[1, :3])
    dist = float((centre - pos) @ fwd) if centre is not None else 1.0
    if not (dist > 0 and math.isfinite(dist)):
        dist = 1.0
    camera.SetPosition(*pos)
    camera.SetFocalPoint(*(pos + fwd * dist))
    camera.SetViewUp(*up)
    half_h = 0.5 * view.height / view.sy
    if view.ortho:
        camera.SetParallelProjection(True)
        camera.SetParallelScale(half_h)
    else:
        camera.SetParallelProjection(False)
        camera.SetViewAngle(math.degrees(2.0 * math.atan(half_h)))
    # principal point off the centre (aperture offsets): VTK's window centre, in [-1, 1] with y up, is
    # where the image centre lies relative to the optical axis, so it is minus the principal point's
    camera.SetWindowCenter(1.0 - 2.0 * view.cx / view.width, 2.0 * view.cy / view.height - 1.0)


def _cells(offsets: np.ndarray, connectivity: np.ndarray):
    from vtkmodules.util.numpy_support import numpy_to_vtkIdTypeArray
    from vtkmodules.vtkCommonDataModel import vtkCellArray

    ca = vtkCellArray()
    ca.SetData(numpy_to_vtkIdTypeArray(np.ascontiguousarray(offsets, np.int64), deep=False),
               numpy_to_vtkIdTypeArray(np.ascontiguousarray(connectivity, np.int64), deep=False))
    return ca


def _fmt(n: int) -> str:
    return f"{n:,}"


def _ordinal(k: int) -> str:
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


class PreviewWindow:
    """Builds the plotter for a scene index; ``screenshot()`` or ``show()`` it."""

    def __init__(self, scene, view: View | None, *, off_screen: bool, size=DEFAULT_SIZE,
                 depth_range: tuple[float, float] | None = None, light: np.ndarray | None = None,
                 budget: int | None = None, stage_label: str = "",
                 light_angles: tuple[float, float] | None = None):
        import pyvista as pv

        self.pv = pv
        self.times: dict[str, float] = {}
        self.messages: list[str] = []
        self.widgets: dict = {}
        t0 = time.perf_counter()
        self.off_screen = off_screen
        self.size = (int(size[0]), int(size[1]))
        self.plotter = pv.Plotter(off_screen=off_screen, window_size=self.size, line_smoothing=False,
                                  title="hairusd preview")
        self.plotter.disable_anti_aliasing()  # exact colours: a pixel of hair is its point's colour
        self.plotter.ren_win.SetMultiSamples(0)
        self.plotter.set_background(BACKGROUND)
        self.software_gl = False
        if budget is None:
            budget = DEFAULT_SEGMENT_BUDGET
            if not off_screen:  # interactive: size the budget to what this OpenGL draws interactively
                self.plotter.ren_win.Render()
                self.software_gl = backend.is_software_renderer(self.plotter.ren_win.ReportCapabilities())
                if self.software_gl:
                    budget = SOFTWARE_SEGMENT_BUDGET
        self.times["window"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        hair_prims = scene.hair_prims()
        meshes = scene.meshes()
        lights = scene.lights()
        self.up_axis = getattr(scene, "up_axis", "Y")
        self.times["read"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        self.hair: HairBuffers = gather_hair(hair_prims, budget)
        self.meshes = gather_meshes(meshes)
        self.bounds = bounds_of(self.hair, self.meshes)
        centre = None if self.bounds is None else self.bounds.mean(axis=0)
        self.stage_label = stage_label
        self.view = view

        # camera: the stage's, else a front view (about the up axis) that frames everything
        if view is not None:
            apply_view(self.plotter.camera, view, centre)
            if abs(view.sx / view.sy - 1.0) > 1e-3:
                self.messages.append("non-square pixels: the preview draws square pixels")
        else:
            right, up, front = up_frame(self.up_axis)
            c = np.zeros(3) if centre is None else centre
            radius = 1.0 if self.bounds is None else max(float(np.linalg.norm(self.bounds[1] - self.bounds[0])) / 2,
                                                         1e-6)
            direction = math.cos(math.radians(15)) * front + math.sin(math.radians(15)) * up
            cam = self.plotter.camera
            cam.SetFocalPoint(*c)
            cam.SetPosition(*(c + direction * radius * 3.0))
            cam.SetViewUp(*up)
            cam.SetViewAngle(30.0)
            self.plotter.renderer.ResetCamera()
        self.plotter.renderer.camera_set = True

        # key light: given (a direction, or azimuth and elevation about the up axis), the stage's first
        # non-dome light, else the renderer's default key
        if light_angles is not None:
            self.light = light_from_angles(*light_angles, self.up_axis)
            self.light_source = "--light"
        elif light is not None:
            self.light = np.asarray(light, np.float64) / np.linalg.norm(light)
            self.light_source = "given direction"
        else:
            found = key_light(lights, centre)
            if found is not None:
                self.light, self.light_source = found
            else:
                cam = self.plotter.camera
                fwd = np.asarray(cam.GetDirectionOfProjection())
                upv = np.asarray(cam.GetViewUp())
                right = np.cross(fwd, upv)
                L = DEFAULT_KEY_CAMERA @ np.stack([right, upv, -fwd])
                self.light, self.light_source = L / np.linalg.norm(L), "default key light (the stage has none)"

        self.mode = "shadow" if self.hair.any_baked else "plain"
        note = front_lit_note(self.light, np.asarray(self.plotter.camera.GetDirectionOfProjection()))
        if note and self.mode == "shadow":
            self.messages.append(note)
        self.depth_range = (0.0, 1.0)
        if depth_range is not None:
            lo, hi = float(depth_range[0]), float(depth_range[1])
            self.depth_range = (lo, hi)
            if self.hair.any_baked:
                self.mode = "depth"
            else:
                self.messages.append("--depth-range needs a bake: showing the plain view")

        self._build_hair()
        self._build_meshes()
        self.times["build"] = time.perf_counter() - t0
        self._text()
        if not off_screen:
            self._controls()

    # -- datasets ---------------------------------------------------------------------------------
    def _build_hair(self) -> None:
        pv = self.pv
        h = self.hair
        self.hair_poly = pv.PolyData()
        self.hair_actor = None
        self.depth_poly = None
        self.depth_actor = None
        if not len(h.points):
            return
        self.hair_poly.points = h.points
        self.hair_poly.SetLines(_cells(h.offsets, np.arange(len(h.points), dtype=np.int64)))
        self.hair_poly.point_data["rgb"] = h.plain.copy()
        self._rgb = self.hair_poly.point_data["rgb"]  # a numpy view of VTK's array: recolour in place
        self.hair_actor = self.plotter.add_mesh(self.hair_poly, scalars="rgb", rgb=True, lighting=False,
                                                line_width=1, show_scalar_bar=False, name="hair",
                                                reset_camera=False)
        if h.any_baked:
            self._baked = ~np.isnan(h.depth)
            self._all_baked = bool(self._baked.all())
            self._seg = segment_starts(h.offsets, len(h.points))
            self.update_light(self.light, render=False)
        self._show_mode()

    def _ensure_depth(self) -> None:
        """The depth-range dataset, built the first time depth mode is shown."""
        if self.depth_poly is not None or not self.hair.any_baked or not len(self.hair.points):
            return
        self._depth_rgb = depth_rgb8(self.hair.depth)
        self.depth_poly = self.pv.PolyData()
        self._update_depth_poly()
        self.depth_actor = self.plotter.add_mesh(self.depth_poly, scalars="rgb", rgb=True, lighting=False,
                                                 line_width=1, show_scalar_bar=False, name="depth",
                                                 reset_camera=False)

    def _build_meshes(self) -> None:
        if self.meshes is None:
            return
        m = self.meshes
        poly = self.pv.PolyData(m.points, m.faces)
        poly.cell_data["rgb"] = m.colors.copy()
        self.plotter.add_mesh(poly, scalars="rgb", rgb=True, show_scalar_bar=False, name="skin",
                              smooth_shading=False, reset_camera=False)

    def _update_depth_poly(self) -> None:
        h = self.hair
        lo, hi = self.depth_range
        extra, extra_d, conn = clip_segments(h.points, h.depth, self._seg, lo, hi)
        pts = np.concatenate([h.points, extra]) if len(extra) else h.points
        rgb = np.concatenate([self._depth_rgb, depth_rgb8(extra_d)]) if len(extra) else self._depth_rgb
        self.depth_segments = len(conn)
        poly = self.depth_poly
        poly.points = pts
        poly.SetLines(_cells(np.arange(0, 2 * len(conn) + 1, 2, dtype=np.int64), conn.ravel()))
        poly.point_data["rgb"] = rgb
        poly.Modified()

    def update_light(self, light: np.ndarray, render: bool = True) -> None:
        """Recolours the self-shadow view for a light direction (world, towards the light)."""
        self.light = np.asarray(light, np.float64) / np.linalg.norm(light)
        h = self.hair
        if self.hair_actor is None or not h.any_baked:
            return
        att = attenuation(h.normals, h.depth, h.optical, self.light.astype(np.float32))
        grey = linear_to_srgb8(att)
        if self._all_baked:
            self._rgb[:] = grey[:, None]
        else:
            self._rgb[:] = np.where(self._baked[:, None], grey[:, None], h.plain)
        self.hair_poly.GetPointData().GetArray("rgb").Modified()
        self._text()
        if render:
            self.plotter.render()

    def set_depth_range(self, lo: float, hi: float, render: bool = True) -> None:
        self.depth_range = (float(lo), float(hi))
        if self.depth_poly is not None:
            self._update_depth_poly()
        self._text()
        if render:
            self.plotter.render()

    def set_mode(self, mode: str, render: bool = True) -> None:
        if mode == "depth" and not self.hair.any_baked:
            return
        self.mode = mode
        self._show_mode()
        self._text()
        if not self.off_screen:
            self._show_widgets()
        if render:
            self.plotter.render()

    def _show_mode(self) -> None:
        if self.mode == "depth":
            self._ensure_depth()
        if self.hair_actor is not None:
            self.hair_actor.SetVisibility(self.mode != "depth")
        if self.depth_actor is not None:
            self.depth_actor.SetVisibility(self.mode == "depth")

    # -- text and controls ------------------------------------------------------------------------
    def info_lines(self) -> list[str]:
        """The stage's hair, then what is drawn of it. Control segments (what the stage holds) and
        line segments (what is drawn: cubic curves are sampled several times per control segment) are
        named as such, so that the two counts cannot be read as one."""
        h = self.hair
        prims = f"{h.prims} prim{'s' if h.prims != 1 else ''}"
        lines = [f"{self.stage_label}: {_fmt(h.hairs_total)} hairs in {prims}, "
                 f"{_fmt(h.segments_total)} control segments"
                 if self.stage_label else f"{_fmt(h.hairs_total)} hairs in {prims}"]
        drawn = f"{_fmt(h.segments_shown)} line segments"
        if h.samples_per_segment > 1:
            drawn += f", {h.samples_per_segment} per control segment"
        if h.step > 1:
            lines.append(f"decimated: every {_ordinal(h.step)} hair drawn ({_fmt(h.hairs_shown)} hairs as {drawn}; "
                         f"budget {_fmt(h.budget)} line segments{', software OpenGL' if self.software_gl else ''})")
        else:
            lines.append(f"all hair drawn ({_fmt(h.hairs_shown)} hairs as {drawn})")
        if h.dropped_nonfinite:
            lines.append(f"{_fmt(h.dropped_nonfinite)} hairs with NaN/inf points not drawn")
        return lines

    def mode_line(self) -> str:
        h = self.hair
        if self.mode == "plain":
            if h.hairs_total == 0:
                return "no hair in this stage"
            return "no self-shadow bake in this stage: plain view (run 'hairusd bake STAGE')"
        if self.mode == "depth":
            lo, hi = self.depth_range
            return f"depth {lo:.2f} .. {hi:.2f} drawn (cyan = depth 0 .. red = depth 1)"
        az, el = angles_from_light(self.light, self.up_axis)
        return (f"self-shadow towards the key light ({self.light_source}): azimuth {az:.0f} deg, "
                f"elevation {el:.0f} deg; grey = transmittance")

    def _text(self) -> None:
        lines = self.info_lines()
        extra = list(self.messages)
        if self.mode != "plain" and self.hair.unbaked_prims:
            extra.append(f"{len(self.hair.unbaked_prims)} prim(s) without a bake drawn plain")
        _boxed(self.plotter.add_text("\n".join(lines + extra), position="upper_left", font_size=9,
                                     color=TEXT_COLOR, name="info", render=False))
        mode = self.mode_line()
        if not self.off_screen:
            mode += ("\nm: self-shadow / depth   arrows: turn the light   r: reset camera   q: quit"
                     if self.hair.any_baked else "\nr: reset camera   q: quit")
        _boxed(self.plotter.add_text(mode, position="lower_left", font_size=9, color=TEXT_COLOR, name="mode",
                                     render=False))

    def _controls(self) -> None:
        pl = self.plotter
        live = "always" if self.hair.segments_shown <= ALWAYS_UPDATE_SEGMENTS else "end"
        style = dict(color=TEXT_COLOR, title_height=0.02, slider_width=0.01, tube_width=0.003,
                     interaction_event=live, pass_widget=False)
        az, el = angles_from_light(self.light, self.up_axis)
        if self.hair.any_baked:
            self.widgets["azimuth"] = pl.add_slider_widget(
                lambda v: self._on_angles(az=v), (-180.0, 180.0), value=az, title="light azimuth",
                pointa=(0.70, 0.92), pointb=(0.97, 0.92), fmt="%.0f", **style)
            self.widgets["elevation"] = pl.add_slider_widget(
                lambda v: self._on_angles(el=v), (-90.0, 90.0), value=el, title="light elevation",
                pointa=(0.70, 0.80), pointb=(0.97, 0.80), fmt="%.0f", **style)
            lo, hi = self.depth_range
            self.widgets["low"] = pl.add_slider_widget(
                lambda v: self._on_depth(lo=v), (0.0, 1.0), value=lo, title="depth low",
                pointa=(0.70, 0.30), pointb=(0.97, 0.30), fmt="%.2f", **style)
            self.widgets["high"] = pl.add_slider_widget(
                lambda v: self._on_depth(hi=v), (0.0, 1.0), value=min(max(hi, 0.0), 1.0), title="depth high",
                pointa=(0.70, 0.18), pointb=(0.97, 0.18), fmt="%.2f", **style)
            pl.add_key_event("m", lambda: self.set_mode("shadow" if self.mode == "depth" else "depth"))
            pl.add_key_event("Left", lambda: self._turn(-10.0, 0.0))
            pl.add_key_event("Right", lambda: self._turn(10.0, 0.0))
            pl.add_key_event("Up", lambda: self._turn(0.0, 10.0))
            pl.add_key_event("Down", lambda: self._turn(0.0, -10.0))
            self._show_widgets()

    def _show_widgets(self) -> None:
        depth = self.mode == "depth"
        for name, w in self.widgets.items():
            w.SetEnabled(int(depth if name in ("low", "high") else not depth))

    def _on_angles(self, az: float | None = None, el: float | None = None) -> None:
        a0, e0 = angles_from_light(self.light, self.up_axis)
        self.update_light(light_from_angles(a0 if az is None else az, e0 if el is None else el, self.up_axis))

    def _turn(self, daz: float, del_: float) -> None:
        if self.mode == "depth":
            return
        az, el = angles_from_light(self.light, self.up_axis)
        az = (az + daz + 180.0) % 360.0 - 180.0
        el = max(-90.0, min(90.0, el + del_))
        for name, v in (("azimuth", az), ("elevation", el)):
            if name in self.widgets:
                self.widgets[name].GetRepresentation().SetValue(v)
        self.update_light(light_from_angles(az, el, self.up_axis))

    def _on_depth(self, lo: float | None = None, hi: float | None = None) -> None:
        lo0, hi0 = self.depth_range
        self.set_depth_range(lo0 if lo is None else lo, hi0 if hi is None else hi)

    # -- output -----------------------------------------------------------------------------------
    def render_image(self) -> np.ndarray:
        """Renders one frame offscreen; (H, W, 3) uint8 RGB, top row first."""
        t0 = time.perf_counter()
        self.plotter.renderer.ResetCameraClippingRange()
        img = self.plotter.screenshot(None, return_img=True)
        self.times["first_frame"] = time.perf_counter() - t0
        return np.ascontiguousarray(img[..., :3])

    def show(self) -> None:
        self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.show()

    def close(self) -> None:
        self.plotter.close()
