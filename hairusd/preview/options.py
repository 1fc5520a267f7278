"""What a preview shows and how: the settings `hairusd preview`'s flags give, each default defined once
here; ``open_preview``, ``screenshot`` and ``show`` take them as keyword arguments, ``viewer.PreviewWindow``
as one record."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PreviewOptions:
    size: tuple[int, int] | None = None  # window or screenshot size; None: the render settings', else the viewer's
    depth_range: tuple[float, float] | None = None  # the depth view over these baked depths (needs a bake)
    light: np.ndarray | None = None  # world direction towards the key light, instead of the stage's key
    light_angles: tuple[float, float] | None = None  # or the key light's azimuth and elevation, degrees
    budget: int | None = None  # segments drawn before decimation; None: from the OpenGL's kind
    mode: str | None = None  # "shaded" (the default where there is hair), "shadow" or "depth"
    shading: str = "fiber"  # the shaded view's model, as the render's --shading
    lobes: tuple = ()  # (control, value) edits of the hairtype's artist controls (lobe_edits.CONTROL_NAMES)
    hairtype: str | None = None  # the HairType prim the lobe edits go to; None: the first
