"""hairusd: hair and fur for USD stages.

Importing the package registers the hairusd schema plugin (HairAPI, HairType)
with USD before any stage is opened; see ``hairusd.schema``.
"""
from hairusd.schema import register_schema as _register_schema

__version__ = "0.1.0"

_register_schema()
