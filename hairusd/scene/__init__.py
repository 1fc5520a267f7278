"""The scene filter chain over the stage scene index: validation, primvar expansion, the render-time
filters (clip, cull, LOD) and the one place they are assembled (pipeline)."""
