"""Reading USD stages into the prim records of hairusd.prims (the stage scene index), and writing
bake layers back."""
