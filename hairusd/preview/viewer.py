"""The pyvista window: one polyline dataset for all hair, skin meshes, text, light, depth and lobe controls.

Three views of the hair share the gathered points:

- shaded (the default where the stage has hair): every drawn point shaded by the render's own vertex
  shading (preview/shading.py: the fibre model, or Kajiya-Kay with ``--shading kajiya-kay``, with the
  hairtypes' colours and the bound materials) under the stage's lights, the key light replaced by the
  one the user turns, self-shadowed by the bake's sphere model where the stage is baked (else
  unshadowed); reshaded when the light, a lobe control or the camera moves;
- self-shadow: the transmittance towards the key light as a grey level (the seed's view);
- depth range: 2-point segments of the parts whose depth is in [low, high], coloured cyan 0 -> red 1,
  rebuilt when the range changes.

Hair is drawn unlit with the colours as given, one pixel wide, so a screenshot's pixels are the
points' colours. A recolouring writes the one uint8 colour array VTK draws from in place (the points,
their tangents and curve parameters stay cached; nothing is gathered again).

While a light slider is held the window shows a thinner hair (preview/drag.py: fewer hairs drawn, the
key shaded at a stride along each) and updates it as the slider moves; on release the full view is
shaded and drawn again.

Interactive controls: sliders for the light's azimuth and elevation (about the stage's up axis), for
the depth range, and (shaded view, fibre model) one artist control of one hairtype; keys: m (next
view: shaded / self-shadow / depth), arrows (turn the light by 10 degrees), c (next artist control),
t (next hairtype), w (write the hairtype's controls back to the stage), r (reset the camera), q (quit).
"""
from __future__ import annotations

import math
import time

import numpy as np

from hairusd.preview import backend, lobe_edits
from hairusd.preview.options import PreviewOptions
from hairusd.preview.colors import attenuation, clip_segments, depth_rgb8, linear_to_srgb8, segment_starts
from hairusd.preview.data import (
    DEFAULT_SEGMENT_BUDGET,
    DRAG_SEGMENT_BUDGET,
    SOFTWARE_SEGMENT_BUDGET,
    HairBuffers,
    bounds_of,
    gather_hair,
    gather_meshes,
    key_light,
)
from hairusd.preview.drag import DragView, needs_drag_view
from hairusd.preview.shading import DRAG_SHADE_STRIDE, PointShading
from hairusd.render.view import View

BACKGROUND = (0.09, 0.10, 0.13)
TEXT_COLOR = (0.92, 0.92, 0.92)
TEXT_BOX_OPACITY = 0.75  # the overlays' background box: hair shows faintly through, text stays legible
DEFAULT_SIZE = (1280, 720)
ALWAYS_UPDATE_SEGMENTS = 600_000  # below this, sliders update while dragging, above on release
MODES = ("shaded", "shadow", "depth")  # what m cycles through (those the stage allows)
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


def camera_matrix(camera) -> np.ndarray:
    """A VTK camera's world -> camera transform as a row-vector 4x4 (the renderer's convention)."""
    m = camera.GetViewTransformMatrix()
    return np.array([[m.GetElement(r, c) for c in range(4)] for r in range(4)], np.float64).T


class PreviewWindow:
    """Builds the plotter for a scene index; ``screenshot()`` or ``show()`` it."""

    def __init__(self, scene, view: View | None, *, off_screen: bool, size=DEFAULT_SIZE,
                 options: PreviewOptions = PreviewOptions(), stage_label: str = "", diagnostics=None):
        import pyvista as pv

        light, light_angles, budget = options.light, options.light_angles, options.budget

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
        self.stage_path = getattr(scene, "stage_path", None)
        self.times["read"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        self.hair: HairBuffers = gather_hair(hair_prims, budget)
        self.meshes = gather_meshes(meshes)
        self.bounds = bounds_of(self.hair, self.meshes)
        self.centre = None if self.bounds is None else self.bounds.mean(axis=0)
        self.stage_label = stage_label
        self.view = view
        self._place_camera(view)
        self._init_light(lights, light, light_angles)
        self.times["gather"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self.point_shading = None
        if len(self.hair.points):
            from hairusd.render.delegate import world_bound

            self.point_shading = PointShading(hair_prims, self.hair, lights, world_bound(hair_prims, meshes),
                                              shading=options.shading, diagnostics=diagnostics)
            self.point_shading.add_key = light is not None or light_angles is not None
        self._init_lobes(hair_prims)
        self.times["shading_setup"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._init_mode(options.mode, options.depth_range)
        self._shaded_key = None  # the camera the shaded colours were computed for
        self._hair_prims = hair_prims
        self.dragging = False  # a light slider is held: the drag view is shown (begin_drag / end_drag)
        self.drag_view: DragView | None = None  # built the first time a drag needs it
        self.drag_budget = DRAG_SEGMENT_BUDGET  # segments a drag frame draws
        self._build_hair()
        self._build_meshes()
        self.times["build"] = time.perf_counter() - t0
        self.plotter.ren_win.AddObserver("StartEvent", self._before_render)
        self._text()
        if not off_screen:
            self._controls()

    # -- set-up -----------------------------------------------------------------------------------
    def _place_camera(self, view: View | None) -> None:
        """The stage's camera, else a front view (about the up axis) that frames everything."""
        if view is not None:
            apply_view(self.plotter.camera, view, self.centre)
            if abs(view.sx / view.sy - 1.0) > 1e-3:
                self.messages.append("non-square pixels: the preview draws square pixels")
        else:
            right, up, front = up_frame(self.up_axis)
            c = np.zeros(3) if self.centre is None else self.centre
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

    def _init_light(self, lights, light, light_angles) -> None:
        """The key light: given (a direction, or azimuth and elevation about the up axis), the stage's first
        non-dome light, else the renderer's default key."""
        if light_angles is not None:
            self.light = light_from_angles(*light_angles, self.up_axis)
            self.light_source = "--light"
        elif light is not None:
            self.light = np.asarray(light, np.float64) / np.linalg.norm(light)
            self.light_source = "given direction"
        else:
            found = key_light(lights, self.centre)
            if found is not None:
                self.light, self.light_source = found
            else:
                cam = self.plotter.camera
                fwd = np.asarray(cam.GetDirectionOfProjection())
                upv = np.asarray(cam.GetViewUp())
                right = np.cross(fwd, upv)
                L = DEFAULT_KEY_CAMERA @ np.stack([right, upv, -fwd])
                self.light, self.light_source = L / np.linalg.norm(L), "default key light (the stage has none)"

    def available_modes(self) -> list[str]:
        if not len(self.hair.points):
            return ["plain"]
        return ["shaded", "shadow", "depth"] if self.hair.any_baked else ["shaded"]

    def _init_mode(self, mode: str | None, depth_range) -> None:
        baked = self.hair.any_baked
        self.mode = "shaded" if len(self.hair.points) else "plain"
        if mode is not None and mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
        if mode in ("shadow", "depth") and len(self.hair.points):
            if baked:
                self.mode = mode
            else:
                self.mode = "plain"
                self.messages.append(f"the {mode} view needs a bake: showing the plain view")
        note = front_lit_note(self.light, np.asarray(self.plotter.camera.GetDirectionOfProjection()))
        if note and self.mode == "shadow":
            self.messages.append(note)
        self.depth_range = (0.0, 1.0)
        if depth_range is not None:
            lo, hi = float(depth_range[0]), float(depth_range[1])
            self.depth_range = (lo, hi)
            if baked:
                self.mode = "depth"
            else:
                self.messages.append("--depth-range needs a bake: showing the shaded view")

    def _init_lobes(self, hair_prims) -> None:
        """The hairtypes whose artist controls the lobe panel edits: each path's records (a hairtype that
        several prims use has a record per prim; an edit goes to all)."""
        from hairusd.lobes import ArtistControls

        self.hairtypes: dict[str, list] = {}
        for hair in hair_prims:
            for ht in hair.hair_types:
                if ht is None:
                    continue
                if ht.controls is None:
                    ht.controls = ArtistControls()
                self.hairtypes.setdefault(ht.path, []).append(ht)
        self.hairtype_index = 0
        self.control_index = 0
        self.lobes_written: list[str] = []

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
        self._recolour()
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

    # -- colours ----------------------------------------------------------------------------------
    def _camera_key(self) -> tuple[np.ndarray, bool]:
        cam = self.plotter.camera
        return camera_matrix(cam), bool(cam.GetParallelProjection())

    def _recolour(self) -> None:
        """The hair's colours for the current view, light and camera, written into VTK's array in place."""
        h = self.hair
        if self.hair_actor is None:
            return
        t0 = time.perf_counter()
        if self.dragging and self.drag_view is not None and self.mode in ("shaded", "shadow"):
            w2c, ortho = self._shaded_key = self._camera_key()
            self.drag_view.recolour(self.mode, w2c, ortho, self.light, self.centre)
            self.times["shade"] = time.perf_counter() - t0
            return
        if self.mode == "shaded":
            w2c, ortho = self._shaded_key = self._camera_key()
            self.point_shading.shade(w2c, ortho, self.light, self.centre, srgb8=self._rgb,
                                     stride=DRAG_SHADE_STRIDE if self.dragging else 1)
        elif self.mode == "shadow" and h.any_baked:
            att = attenuation(h.normals, h.depth, h.optical, self.light.astype(np.float32))
            grey = linear_to_srgb8(att)
            if self._all_baked:
                self._rgb[:] = grey[:, None]
            else:
                self._rgb[:] = np.where(self._baked[:, None], grey[:, None], h.plain)
        elif self.mode == "plain":
            self._rgb[:] = h.plain
        else:
            return
        self.times["shade"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self.hair_poly.GetPointData().GetArray("rgb").Modified()
        self.times["mark"] = time.perf_counter() - t0

    def _before_render(self, *_args) -> None:
        """Reshades before a frame is drawn where the camera moved since the shaded colours were made."""
        if self.mode != "shaded" or self.hair_actor is None or self._shaded_key is None:
            return
        w2c, ortho = self._camera_key()
        if ortho != self._shaded_key[1] or not np.array_equal(w2c, self._shaded_key[0]):
            self._recolour()

    def update_light(self, light: np.ndarray, render: bool = True) -> None:
        """Recolours the shaded or self-shadow view for a light direction (world, towards the light); a stage
        lit by domes alone gains the key light turned so."""
        self.light = np.asarray(light, np.float64) / np.linalg.norm(light)
        if self.point_shading is not None:
            self.point_shading.add_key = True
        if self.mode in ("shaded", "shadow"):
            self._recolour()
        if not self.dragging:  # while a slider is held it shows the angle; the overlay follows on release
            self._text()
        if render:
            self.plotter.render()

    def begin_drag(self) -> None:
        """A light slider is held: from now each light move shades the key at the drag stride, and where the
        drawn hair has more segments than a drag frame draws, the thinner drag view is shown instead."""
        if self.dragging or self.hair_actor is None or self.mode not in ("shaded", "shadow"):
            return
        self.dragging = True
        if needs_drag_view(self.hair, self.drag_budget):
            if self.drag_view is None:
                self.drag_view = DragView(self.plotter, self._hair_prims, self.point_shading, _cells,
                                          self.drag_budget)
            self.hair_actor.SetVisibility(False)
            self.drag_view.show(True)
        self._recolour()

    def end_drag(self, render: bool = True) -> None:
        """The slider is let go: the full view shaded at every point and shown again."""
        if not self.dragging:
            return
        self.dragging = False
        if self.drag_view is not None:
            self.drag_view.show(False)
        self._show_mode()
        self._recolour()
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
        if mode not in self.available_modes():
            return
        self.mode = mode
        self._recolour()
        self._show_mode()
        self._text()
        self._show_widgets()
        if render:
            self.plotter.render()

    def next_mode(self) -> None:
        modes = self.available_modes()
        self.set_mode(modes[(modes.index(self.mode) + 1) % len(modes)] if self.mode in modes else modes[0])

    def _show_mode(self) -> None:
        if self.mode == "depth":
            self._ensure_depth()
        if self.hair_actor is not None:
            self.hair_actor.SetVisibility(self.mode != "depth")
        if self.depth_actor is not None:
            self.depth_actor.SetVisibility(self.mode == "depth")

    # -- artist controls --------------------------------------------------------------------------
    @property
    def hairtype(self) -> str | None:
        """The hairtype the lobe panel edits."""
        names = list(self.hairtypes)
        return names[self.hairtype_index % len(names)] if names else None

    @property
    def control(self) -> lobe_edits.Control:
        return lobe_edits.CONTROLS[self.control_index % len(lobe_edits.CONTROLS)]

    def controls_of(self, hairtype: str | None = None):
        """The ArtistControls of a hairtype (the current one by default), as the shading reads them."""
        return self.hairtypes[hairtype or self.hairtype][0].controls

    def set_control(self, name: str, value, hairtype: str | None = None, render: bool = True) -> None:
        """Edits one artist control of a hairtype (every record of it), rebuilds the fibre rows, reshades."""
        path = hairtype or self.hairtype
        if path not in self.hairtypes:
            raise ValueError(f"{path}: not a hairtype of the drawn hair ({', '.join(self.hairtypes) or 'none'})")
        for ht in self.hairtypes[path]:
            lobe_edits.apply_edit(ht.controls, name, value)
        if self.point_shading is not None:
            self.point_shading.refresh()
        if self.drag_view is not None and self.drag_view.shading is not None:
            self.drag_view.shading.refresh()
        if self.mode == "shaded":
            self._recolour()
        self._text()
        if render:
            self.plotter.render()

    def write_lobes(self, hairtype: str | None = None, strict: bool = False) -> str:
        """Writes the hairtype's controls back to the stage (lobe_edits.write_controls); the line saying
        what changed, or why nothing did (strict: an InputError instead)."""
        from hairusd.errors import InputError

        path = hairtype or self.hairtype
        try:
            if path is None or self.stage_path is None:
                raise InputError(f"{self.stage_path}: no HairType to write the lobe controls of")
            line = lobe_edits.write_controls(self.stage_path, path, self.controls_of(path))
        except InputError as e:
            if strict:
                raise
            line = str(e)
        self.lobes_written.append(line)
        return line

    def _cycle(self, hairtype: int = 0, control: int = 0) -> None:
        self.hairtype_index += hairtype
        self.control_index += control
        w = self.widgets.get("lobe")
        if w is not None:
            rep = w.GetRepresentation()
            rep.SetMinimumValue(self.control.lo)
            rep.SetMaximumValue(self.control.hi)
            rep.SetValue(float(lobe_edits.get_value(self.controls_of(), self.control.name)))
            rep.SetTitleText(self._lobe_title())
        self._text()
        self.plotter.render()

    def _lobe_title(self) -> str:
        return f"{self.control.name} of {self.hairtype.rsplit('/', 1)[-1]}"

    def _on_lobe(self, value: float) -> None:
        if self.hairtype is not None:
            self.set_control(self.control.name, float(value))

    def _on_write(self) -> None:
        self.messages = [m for m in self.messages if m not in self.lobes_written]
        self.messages.append(self.write_lobes())
        self._text()
        self.plotter.render()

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
            lines.append(f"decimated: every {_ordinal(h.step)} hair drawn ({_fmt(h.hairs_shown)} of "
                         f"{_fmt(h.hairs_total)} hairs as {drawn}; budget {_fmt(h.budget)} line segments"
                         f"{', software OpenGL' if self.software_gl else ''})")
        else:
            lines.append(f"all hair drawn ({_fmt(h.hairs_shown)} of {_fmt(h.hairs_total)} hairs as {drawn})")
        if h.dropped_nonfinite:
            lines.append(f"{_fmt(h.dropped_nonfinite)} hairs with NaN/inf points not drawn")
        return lines

    def self_shadow_text(self) -> str:
        ps = self.point_shading
        baked = sum(p.baked for p in ps.prims) if ps else 0
        if not baked:
            return "unshadowed (no self-shadow bake; run 'hairusd bake STAGE')"
        if baked < len(ps.prims):
            return f"the bake's sphere model ({len(ps.prims) - baked} prim(s) without a bake unshadowed)"
        return "self-shadowed by the bake's sphere model"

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
        if self.mode == "shaded":
            ps = self.point_shading
            model = "fibre model" if ps.model == "fiber" else "Kajiya-Kay"
            others = [p for p in ps.light_paths() if p != ps.key_path]
            if ps.key_path is None:
                return (f"shaded ({model}, as the render) by {', '.join(others)}\n(no key light: turning the light "
                        f"adds one); {self.self_shadow_text()}")
            return (f"shaded ({model}, as the render) by key {ps.key_path} turned to azimuth {az:.0f} deg, "
                    f"elevation {el:.0f} deg\n{'also lit by ' + ', '.join(others) + '; ' if others else ''}"
                    f"{self.self_shadow_text()}")
        return (f"self-shadow towards the key light ({self.light_source}): azimuth {az:.0f} deg, "
                f"elevation {el:.0f} deg; grey = transmittance")

    def lobe_line(self) -> str | None:
        """The lobe slider's control and hairtype (in a screenshot only where a control was moved)."""
        if self.mode != "shaded" or self.point_shading is None or self.point_shading.model != "fiber":
            return None
        if self.off_screen and (self.hairtype is None or self.controls_of().is_physical()):
            return None
        if self.hairtype is None:
            return "lobe controls: the stage has no HairType to edit"
        value = lobe_edits.get_value(self.controls_of(), self.control.name)
        return f"lobe control {self.control.name} = {value:g} of {self.hairtype}"

    def _text(self) -> None:
        lines = self.info_lines()
        extra = list(self.messages)
        if self.mode not in ("plain", "shaded") and self.hair.unbaked_prims:
            extra.append(f"{len(self.hair.unbaked_prims)} prim(s) without a bake drawn plain")
        _boxed(self.plotter.add_text("\n".join(lines + extra), position="upper_left", font_size=9,
                                     color=TEXT_COLOR, name="info", render=False))
        mode = self.mode_line()
        lobe = self.lobe_line()
        if lobe:
            mode += "\n" + lobe
        if not self.off_screen and len(self.hair.points):
            keys = "m: next view   " if len(self.available_modes()) > 1 else ""
            keys += "arrows: turn the light   "
            if lobe and self.hairtype is not None:
                keys += "c: next control   t: next hairtype   w: write to the stage   "
            mode += "\n" + keys + "r: reset camera   q: quit"
        elif not self.off_screen:
            mode += "\nr: reset camera   q: quit"
        _boxed(self.plotter.add_text(mode, position="lower_left", font_size=9, color=TEXT_COLOR, name="mode",
                                     render=False))

    def _controls(self) -> None:
        pl = self.plotter
        if not len(self.hair.points):
            return
        live = "always" if self.hair.segments_shown <= ALWAYS_UPDATE_SEGMENTS else "end"
        style = dict(color=TEXT_COLOR, title_height=0.02, slider_width=0.01, tube_width=0.003,
                     interaction_event=live, pass_widget=False)
        # the light sliders update as they move: while held they show the drag view (begin_drag)
        light_style = dict(style, interaction_event="always")
        az, el = angles_from_light(self.light, self.up_axis)
        self.widgets["azimuth"] = pl.add_slider_widget(
            lambda v: self._on_angles(az=v), (-180.0, 180.0), value=az, title="light azimuth",
            pointa=(0.70, 0.92), pointb=(0.97, 0.92), fmt="%.0f", **light_style)
        self.widgets["elevation"] = pl.add_slider_widget(
            lambda v: self._on_angles(el=v), (-90.0, 90.0), value=el, title="light elevation",
            pointa=(0.70, 0.80), pointb=(0.97, 0.80), fmt="%.0f", **light_style)
        for name in ("azimuth", "elevation"):
            self.widgets[name].AddObserver("StartInteractionEvent", lambda *_: self.begin_drag())
            self.widgets[name].AddObserver("EndInteractionEvent", lambda *_: self.end_drag())
        if self.hair.any_baked:
            lo, hi = self.depth_range
            self.widgets["low"] = pl.add_slider_widget(
                lambda v: self._on_depth(lo=v), (0.0, 1.0), value=lo, title="depth low",
                pointa=(0.70, 0.30), pointb=(0.97, 0.30), fmt="%.2f", **style)
            self.widgets["high"] = pl.add_slider_widget(
                lambda v: self._on_depth(hi=v), (0.0, 1.0), value=min(max(hi, 0.0), 1.0), title="depth high",
                pointa=(0.70, 0.18), pointb=(0.97, 0.18), fmt="%.2f", **style)
        if self.hairtype is not None and self.point_shading.model == "fiber":
            c = self.control
            self.widgets["lobe"] = pl.add_slider_widget(
                self._on_lobe, (c.lo, c.hi), value=float(lobe_edits.get_value(self.controls_of(), c.name)),
                title=self._lobe_title(), pointa=(0.70, 0.66), pointb=(0.97, 0.66), fmt="%.2f", **style)
            pl.add_key_event("c", lambda: self._cycle(control=1))
            pl.add_key_event("t", lambda: self._cycle(hairtype=1))
            pl.add_key_event("w", self._on_write)
        pl.add_key_event("m", self.next_mode)
        pl.add_key_event("Left", lambda: self._turn(-10.0, 0.0))
        pl.add_key_event("Right", lambda: self._turn(10.0, 0.0))
        pl.add_key_event("Up", lambda: self._turn(0.0, 10.0))
        pl.add_key_event("Down", lambda: self._turn(0.0, -10.0))
        self._show_widgets()

    def _show_widgets(self) -> None:
        for name, w in self.widgets.items():
            shown = {"low": self.mode == "depth", "high": self.mode == "depth",
                     "lobe": self.mode == "shaded"}.get(name, self.mode in ("shaded", "shadow"))
            w.SetEnabled(int(shown))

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
        self.plotter.render()  # (pyvista's screenshot renders only the first frame itself)
        img = self.plotter.screenshot(None, return_img=True)
        self.times["first_frame"] = time.perf_counter() - t0
        return np.ascontiguousarray(img[..., :3])

    def show(self) -> None:
        self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.show()

    def close(self) -> None:
        self.plotter.close()
