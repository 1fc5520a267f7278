"""Image outputs: OpenEXR with AOVs and an sRGB PNG beside it."""
