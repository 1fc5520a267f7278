"""The versions under test (numpy, usd-core, hairusd, where it is installed, when its core was built)."""
import json
import os
import time

import numpy
from pxr import Usd

import hairusd
from hairusd import _core

if __name__ == "__main__":
    built = time.localtime(os.path.getmtime(_core.__file__))
    print(json.dumps({"numpy": numpy.__version__, "usd": ".".join(map(str, Usd.GetVersion())),
                      "hairusd": hairusd.__version__, "hairusd_installed": os.path.dirname(hairusd.__file__),
                      "core_built": time.strftime("%Y-%m-%d %H:%M:%S", built)}))
