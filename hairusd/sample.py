"""The bundled sample stage that `hairusd render` draws when given no stage."""
from __future__ import annotations

from pathlib import Path

from hairusd.errors import InputError

DEFAULT_STAGE = "furball.usda"
_PACKAGED = Path(__file__).resolve().parent / "sample_stages"


def default_stage_path() -> Path:
    path = _PACKAGED / DEFAULT_STAGE
    if not path.is_file():
        raise InputError(f"the bundled sample stage {path} is missing from this installation; "
                         "pass a stage to render")
    return path
