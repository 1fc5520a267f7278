"""The one place where the scene filter chain is assembled (docs/design.md §2).

stage scene index -> validation -> materials -> (render-time filters: clip, cull, LOD) ->
delegate. Each filter wraps the previous index and rewrites one aspect of it,
like Hydra's scene-index filters; everything it does not rewrite passes through.
"""
from __future__ import annotations

import os

from pxr import Usd

from hairusd.errors import Diagnostics
from hairusd.scene.materials import MaterialFilter
from hairusd.scene.validate import ValidationFilter
from hairusd.stage.reader import StageSceneIndex, default_time, open_stage


def build_scene(stage: Usd.Stage | str | os.PathLike, time: float | Usd.TimeCode | None = None,
                diagnostics: Diagnostics | None = None, purposes=None, filters=()):
    """Open (if given a path) and index a stage, then chain the filters.

    ``filters`` are callables ``f(index, diagnostics) -> index`` appended after
    validation (the renderer passes its clip/cull/LOD filters here).
    """
    diagnostics = diagnostics or Diagnostics()
    if not isinstance(stage, Usd.Stage):
        stage = open_stage(stage)
    if time is None:
        time = default_time(stage, diagnostics)
    elif not isinstance(time, Usd.TimeCode):
        time = Usd.TimeCode(float(time))
    kwargs = {"purposes": tuple(purposes)} if purposes else {}
    index = StageSceneIndex(stage, time, diagnostics, **kwargs)
    index = ValidationFilter(index, diagnostics)
    index = MaterialFilter(index, diagnostics)  # each hair prim's bound material (scene.materials)
    for make_filter in filters:
        index = make_filter(index, diagnostics)
    return index
