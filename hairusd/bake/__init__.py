"""The self-shadow bake: scene -> one voxel grid of all hair -> normal and depth per control point."""
