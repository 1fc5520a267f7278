"""The render delegate: syncs scene prims into core buffers and runs the passes."""
