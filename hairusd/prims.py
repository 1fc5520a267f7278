"""Prim records: what the stage scene index (stage.reader) hands to the scene filters and delegates.

Plain data, read once from USD and never flattened: arrays are numpy views of
the USD arrays (float32/int32), transforms are float64 4x4 in USD's row-vector
convention (p_world = [p, 1] @ to_world). Rprims (hair, mesh) and sprims
(camera, light, render settings) follow Hydra's split.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CURVE_TYPES = ("linear", "cubic")
BASES = ("bezier", "bspline", "catmullRom")
WRAPS = ("nonperiodic", "periodic", "pinned")
INTERPOLATIONS = ("constant", "uniform", "varying", "vertex")


@dataclass
class Primvar:
    """One primvar as authored: values (flattened when indexed) and interpolation."""

    name: str
    values: np.ndarray
    interpolation: str
    interpolation_authored: bool = True

    @property
    def interp_code(self) -> int:
        return INTERPOLATIONS.index(self.interpolation)


@dataclass
class HairType:
    """A HairType prim: what a group of hairs shares (colour/opacity along the strand, Kajiya-Kay)."""

    path: str
    color: np.ndarray  # (S, 3) samples root -> tip
    color_maps: list[str]  # resolved paths, "" where the constant applies
    opacity: np.ndarray  # (S,)
    opacity_maps: list[str]
    # the rest as authored, or the schema's fallbacks (hairusd.defaults.HAIR_TYPE)
    diffuse: float
    specular: float
    specular_exponent: float
    specular_color: tuple[float, float, float]
    shadow_density: float
    width_scale: float
    cull_fade_angle: float
    cull_angle: float
    # the artist controls over the fibre model (hairusd.lobes.ArtistControls: HairLobesAPI), set by the reader
    controls: object | None = None
    # the fibre model's attributes as authored, by _core.FiberParams field name ("absorption": the
    # token); what is not authored takes the FiberParams fallback (render.delegate.fiber_params)
    fiber: dict = field(default_factory=dict)

    @classmethod
    def from_values(cls, path: str, values: dict, color_maps, opacity_maps) -> "HairType":
        """The record from its attributes' values by field name (colour and opacity as samples, the
        rest scalars or an RGB triple); ``color_maps(count)`` and ``opacity_maps(count)`` give the
        resolved texture paths of that many samples."""
        color = np.array(values["color"], np.float32).reshape(-1, 3)
        opacity = np.array(values["opacity"], np.float32).reshape(-1)
        scalars = {k: float(v) for k, v in values.items() if k not in ("color", "opacity", "specular_color")}
        return cls(path=path, color=color, color_maps=color_maps(len(color)), opacity=opacity,
                   opacity_maps=opacity_maps(len(opacity)),
                   specular_color=tuple(float(c) for c in values["specular_color"]), **scalars)


@dataclass
class AuthoredPerHair:
    """The primvars that ``scene.validate`` reduces to plain arrays, as the stage reader found them
    (interpolation unresolved, sizes unchecked). Read by the validator only."""

    hairtype: Primvar | None = None
    root_uv: Primvar | None = None
    self_shadow_normal: Primvar | None = None
    self_shadow_depth: Primvar | None = None


@dataclass
class HairPrim:
    """A BasisCurves prim (or one instance of it) in object space.

    Every field has one type, before and after validation. The stage reader leaves the hairtype,
    root uv and bake in ``authored``; ``scene.validate`` checks them and fills the array fields
    (None until then, and where the prim has no such data). The Primvar fields hold the resolved
    interpolation once validated.
    """

    path: str
    source: str  # the layer file the prim's points come from, for messages
    points: np.ndarray  # (N, 3) float32
    counts: np.ndarray  # (C,) int32
    curve_type: str
    basis: str
    wrap: str
    to_world: np.ndarray  # (4, 4) float64
    widths: Primvar | None = None
    normals: Primvar | None = None
    display_color: Primvar | None = None
    display_opacity: Primvar | None = None
    authored: AuthoredPerHair = field(default_factory=AuthoredPerHair)
    # set by scene.validate from ``authored``:
    hairtype: np.ndarray | None = None  # (C,) int32, -1 = no hairtype
    hair_types: list[HairType | None] = field(default_factory=list)
    root_uv: np.ndarray | None = None  # (C, 2) float32
    root_uv_name: str | None = None
    self_shadow_normal: np.ndarray | None = None  # (N, 3) float32, object space
    self_shadow_depth: np.ndarray | None = None  # (N,) float32
    self_shadow_scale: float | None = None
    has_hair_api: bool = False
    primvar_names: list[str] = field(default_factory=list)
    instance: int | None = None  # PointInstancer instance index, when instanced
    prototype_key: str = ""  # shared by every instance of the same geometry
    nonfinite_points: int = 0
    # set by the render-time scene filters (clip, cull, LOD); None = every hair at full weight
    curve_weight: np.ndarray | None = None  # (C,) float32 opacity weight in [0, 1], 0 = dropped
    curve_width_scale: np.ndarray | None = None  # (C,) float32 width multiplier
    # set by scene.materials: the bound material (a HairMaterial), None where none is bound
    material: object | None = None
    # motion: the reader sets ``animated`` where the points may move (time samples, velocities) or the
    # transform may vary; render.motion fills the keys for a frame's shutter where the prim moves in it
    animated: bool = False
    motion_times: np.ndarray | None = None  # (M,) float32 shutter fractions, increasing, 0 open .. 1 close
    motion_points: np.ndarray | None = None  # (M, N, 3) float32 object space, at those times
    motion_to_world: np.ndarray | None = None  # (M, 4, 4) float64

    @property
    def codes(self) -> tuple[int, int, int]:
        """(type, basis, wrap) as the core's integer codes."""
        return (CURVE_TYPES.index(self.curve_type), BASES.index(self.basis), WRAPS.index(self.wrap))

    @property
    def curve_count(self) -> int:
        return int(self.counts.shape[0])

    @property
    def point_count(self) -> int:
        return int(self.points.shape[0])

    @property
    def baked(self) -> bool:
        return self.self_shadow_normal is not None and self.self_shadow_depth is not None


@dataclass
class MeshPrim:
    """A triangulated mesh: occludes hair and acts as skin."""

    path: str
    points: np.ndarray  # (N, 3) float32
    triangles: np.ndarray  # (T, 3) int32 indices into points
    to_world: np.ndarray
    display_color: tuple[float, float, float] = (0.5, 0.5, 0.5)
    closed: bool = False


@dataclass
class CameraPrim:
    path: str
    to_world: np.ndarray  # camera to world, float64; camera looks down -Z, +Y up
    projection: str  # "perspective" | "orthographic"
    focal_length: float  # in tenths of a scene unit
    horizontal_aperture: float
    vertical_aperture: float
    horizontal_aperture_offset: float = 0.0
    vertical_aperture_offset: float = 0.0
    clipping_range: tuple[float, float] = (1.0, 1.0e6)
    shutter_open: float = 0.0  # time codes relative to the frame (USD's fallbacks: 0, 0 = no motion blur)
    shutter_close: float = 0.0


@dataclass
class LightPrim:
    path: str
    kind: str  # distant | sphere | rect | disk | dome | cylinder | other
    to_world: np.ndarray
    color: tuple[float, float, float]
    intensity: float
    exposure: float
    radius: float = 0.5  # sphere, disk, cylinder
    width: float = 1.0  # rect
    height: float = 1.0  # rect
    length: float = 1.0  # cylinder, along its X axis
    angle: float = 0.53  # distant: angular diameter in degrees
    normalize: bool = False  # divide the emission by the world-space surface area
    treat_as_point: bool = False  # sphere: draw as a point of the same power
    shadow: bool = True  # inputs:shadow:enable
    texture: str = ""  # dome: resolved inputs:texture:file ("" without one)
    texture_format: str = "automatic"  # dome: inputs:texture:format
    cone_angle: float | None = None  # ShapingAPI shaping:cone:angle in degrees where authored (None: unshaped)
    cone_softness: float = 0.0  # shaping:cone:softness, clamped to [0, 1]
    focus: float = 0.0  # shaping:focus (rect/disk), >= 0

    @property
    def radiance(self) -> np.ndarray:
        """colour x intensity x 2^exposure."""
        return np.asarray(self.color, np.float64) * self.intensity * (2.0 ** self.exposure)


@dataclass
class RenderProductRecord:
    path: str
    product_name: str
    camera: str | None = None
    resolution: tuple[int, int] | None = None
    pixel_aspect_ratio: float | None = None
    aspect_ratio_conform_policy: str | None = None
    data_window_ndc: tuple[float, float, float, float] | None = None


@dataclass
class RenderSettingsRecord:
    path: str
    camera: str | None
    resolution: tuple[int, int]
    pixel_aspect_ratio: float
    aspect_ratio_conform_policy: str
    data_window_ndc: tuple[float, float, float, float]
    included_purposes: list[str]
    products: list[RenderProductRecord]
    is_stage_default: bool = False
    disable_motion_blur: bool = False
