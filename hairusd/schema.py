"""Registration of the codeless hairusd schema plugin (HairAPI, HairType).

Runs on ``import hairusd``. USD builds its schema registry once, the first time
a stage file is opened or ``Usd.SchemaRegistry()`` is called; a plugin
registered after that is silently ignored. We register, then check that the
registry knows HairAPI, and say clearly when it does not.
"""
from __future__ import annotations

import os
import warnings
from pathlib import Path

from pxr import Plug, Usd

SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"

_state = {"registered": False, "checked": False}


class SchemaRegistrationWarning(UserWarning):
    """The hairusd schema could not be registered with USD in this process."""


def register_schema() -> bool:
    """Register the plugin and report whether the schema registry knows HairAPI."""
    if _state["checked"]:
        return _state["registered"]
    if (SCHEMA_DIR / "plugInfo.json").is_file():
        Plug.Registry().RegisterPlugins(str(SCHEMA_DIR))
    ok = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("HairAPI") is not None
    _state.update(registered=ok, checked=True)
    if not ok:
        warnings.warn(
            "hairusd: the HairAPI/HairType schema did not register: USD's schema registry was "
            "built before 'import hairusd' (a stage was opened first). Import hairusd before "
            f"opening stages, or set PXR_PLUGINPATH_NAME={SCHEMA_DIR}{os.pathsep}$PXR_PLUGINPATH_NAME. "
            "Hair still renders; schema fallbacks are unavailable.",
            SchemaRegistrationWarning,
            stacklevel=3,
        )
    return ok


def schema_registered() -> bool:
    """True when HairAPI and HairType are known to this process's schema registry."""
    return register_schema()
