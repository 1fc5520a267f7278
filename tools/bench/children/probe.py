"""Where hairusd imports from, once every module a benchmark uses imports (the snapshot's check)."""
import os

import hairusd
import hairusd._core  # noqa: F401
import hairusd.bake.selfshadow  # noqa: F401
import hairusd.cli  # noqa: F401
import hairusd.render.frame  # noqa: F401
import hairusd.scene.pipeline  # noqa: F401

if __name__ == "__main__":
    print(os.path.dirname(hairusd.__file__))
