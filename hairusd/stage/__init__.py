"""Reading USD stages into the scene records of hairusd.scene, and writing back."""
