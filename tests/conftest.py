"""pytest configuration: refuse to test a source tree instead of the installed package."""
import hairusd

if not hasattr(__import__("hairusd", fromlist=["_core"]), "_core"):
    raise RuntimeError(
        f"hairusd imported from {hairusd.__file__} has no compiled core: install it with "
        "'pip install .[test]' and run 'pytest' (not 'python -m pytest', which puts the source tree first)")

pytest_plugins = ["helpers"]
