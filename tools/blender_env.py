#!/usr/bin/env python3
"""Create (once) and check the virtual environment with Blender as a Python module, for the
Blender round-trip tests (tests/test_blender_roundtrip.py, tools/blender_roundtrip.py).

PyPI's ``bpy`` 5.0.1 is the newest for Python 3.11 and needs numpy < 2, so it cannot share
hairusd's environment: it gets its own venv, cached (default ``~/.cache/hairusd/bpy-venv``, or
``$HAIRUSD_BPY_VENV``, or ``--venv``) so that later runs only check it (about a second). The venv
is ready when it holds the stamp file ``hairusd-bpy.json``, written after ``import bpy`` worked.

    python tools/blender_env.py [--venv DIR] [--python PY3.11] [--system-libs] [--force]

Without a Python 3.11 on the machine (Debian 13 has 3.13) it asks uv (installed from PyPI) for a
managed 3.11, which uv downloads from python-build-standalone's releases. On success prints the
venv's Python on stdout and exits 0. When bpy cannot be installed (no Python 3.11 to be had, no
network, pip fails, or ``import bpy`` fails) it says why on stderr, leaves no stamp (the
tests then skip and say why) and exits 1; it never touches anything outside the venv, except with
``--system-libs``: when ``import bpy`` lacks X11/OpenGL shared libraries and this runs as root
with apt-get, it installs the Debian packages that provide them (what a fresh Debian CI machine
needs). Needs about 1 GB of disk.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

BPY = "bpy==5.0.1"
NUMPY = "numpy<2"
BPY_VERSION = "5.0.1"
PYTHON = (3, 11)
STAMP = "hairusd-bpy.json"
DEFAULT_VENV = Path.home() / ".cache" / "hairusd" / "bpy-venv"
# shared libraries bpy 5.0.1's __init__.so links (ldd) -> Debian packages
DEBIAN_PACKAGES = {
    "libX11.so.6": "libx11-6", "libXrender.so.1": "libxrender1", "libXfixes.so.3": "libxfixes3",
    "libXi.so.6": "libxi6", "libxkbcommon.so.0": "libxkbcommon0", "libSM.so.6": "libsm6",
    "libICE.so.6": "libice6", "libGL.so.1": "libgl1", "libXext.so.6": "libxext6", "libxcb.so.1": "libxcb1",
    "libXxf86vm.so.1": "libxxf86vm1", "libXkbcommon.so.0": "libxkbcommon0",
}
CHECK = ("import json, sys, bpy, numpy; print(json.dumps({'bpy': bpy.app.version_string, "
         "'numpy': numpy.__version__, 'python': sys.version.split()[0]}))")


def venv_dir(arg: str | None = None) -> Path:
    return Path(arg or os.environ.get("HAIRUSD_BPY_VENV") or DEFAULT_VENV).expanduser()


def venv_python(venv: Path) -> Path:
    return venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def ready(venv: Path) -> dict | None:
    """The stamp of a ready venv, or None."""
    stamp = venv / STAMP
    if not stamp.is_file() or not venv_python(venv).exists():
        return None
    try:
        info = json.loads(stamp.read_text())
    except ValueError:
        return None
    return info if info.get("bpy") == BPY_VERSION else None


def say(message: str) -> None:
    print(f"blender_env: {message}", file=sys.stderr, flush=True)


def find_python(explicit: str | None) -> str | None:
    if explicit:
        return explicit
    if sys.version_info[:2] == PYTHON:
        return sys.executable
    name = f"python{PYTHON[0]}.{PYTHON[1]}"
    found = shutil.which(name)
    if found:
        return found
    for candidate in (f"/usr/bin/{name}", f"/usr/local/bin/{name}"):
        if os.path.exists(candidate):
            return candidate
    return None


def check_import(python: Path, timeout: float = 300) -> tuple[dict | None, str]:
    try:
        proc = subprocess.run([str(python), "-c", CHECK], capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, str(exc)
    if proc.returncode != 0:
        return None, proc.stderr.strip()
    try:
        return json.loads(proc.stdout.strip().splitlines()[-1]), ""
    except (ValueError, IndexError):
        return None, proc.stdout + proc.stderr


def missing_libraries(error_text: str) -> list[str]:
    return sorted(set(re.findall(r"(lib[\w.+-]+\.so[.\d]*): cannot open shared object file", error_text)))


def install_system_libs(libs: list[str]) -> bool:
    """All of bpy's X11/OpenGL packages at once (the loader names only the first library it misses)."""
    if not any(lib in DEBIAN_PACKAGES for lib in libs):
        return False
    packages = sorted(set(DEBIAN_PACKAGES.values()))
    if os.geteuid() != 0 or not shutil.which("apt-get"):
        say(f"import bpy needs {', '.join(libs)}: on Debian/Ubuntu, as root: "
            f"apt-get install -y --no-install-recommends {' '.join(packages)}")
        return False
    say(f"installing {' '.join(packages)} (import bpy needs {', '.join(libs)})")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for cmd in (["apt-get", "update"], ["apt-get", "install", "-y", "--no-install-recommends", *packages]):
        if subprocess.run(cmd, env=env, stdout=sys.stderr).returncode != 0:
            say(f"'{' '.join(cmd)}' failed")
            return False
    return True


def dir_size(path: Path) -> int:
    total = 0
    for root, _, files in os.walk(path):
        for f in files:
            try:
                total += os.lstat(os.path.join(root, f)).st_size
            except OSError:
                pass
    return total


def _pip_install(pip: list[str], venv: Path) -> bool:
    t0 = time.perf_counter()
    say(f"pip install {BPY} '{NUMPY}' (about 1 GB, under a minute on a fast network)")
    proc = subprocess.run([*pip, BPY, NUMPY], capture_output=True, text=True)
    if proc.returncode != 0:
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-5:])
        say(f"pip cannot install {BPY} here:\n{tail}")
        return False
    say(f"installed in {time.perf_counter() - t0:.0f} s, {dir_size(venv) / 2**20:.0f} MiB")
    return True


def create(venv: Path, python: str) -> bool:
    """A fresh venv with bpy and numpy<2; False (after saying why) when that fails."""
    if venv.exists():
        shutil.rmtree(venv)
    venv.parent.mkdir(parents=True, exist_ok=True)
    say(f"creating {venv} with {python}")
    proc = subprocess.run([python, "-m", "venv", str(venv)], capture_output=True, text=True)
    pip = [str(venv_python(venv)), "-m", "pip"]
    if proc.returncode != 0:
        # a Python without ensurepip (Debian without python3.X-venv): a venv without pip, filled by
        # this Python's own pip through --python (pip >= 22.3)
        shutil.rmtree(venv, ignore_errors=True)
        proc2 = subprocess.run([python, "-m", "venv", "--without-pip", str(venv)], capture_output=True, text=True)
        if proc2.returncode != 0:
            say(f"cannot create a virtual environment with {python}: {proc.stderr.strip() or proc2.stderr.strip()}")
            return False
        pip = [sys.executable, "-m", "pip", "--python", str(venv_python(venv))]
    return _pip_install([*pip, "install", "--disable-pip-version-check", "--no-input", "-q"], venv)


def create_with_uv(venv: Path) -> bool:
    """No Python 3.11 on this machine (e.g. Debian 13): uv (from PyPI) fetches a managed 3.11."""
    uv = shutil.which("uv")
    if uv is None:
        tool = venv.parent / "uv-tool"
        uv = str(tool / "bin" / "uv")
        if not os.path.exists(uv):
            say(f"no Python {PYTHON[0]}.{PYTHON[1]} here: installing uv from PyPI to fetch one")
            proc = subprocess.run([sys.executable, "-m", "pip", "install", "--disable-pip-version-check", "-q",
                                   "--target", str(tool), "uv"], capture_output=True, text=True)
            if proc.returncode != 0 or not os.path.exists(uv):
                say(f"cannot install uv: {(proc.stderr.strip().splitlines() or ['?'])[-1]}")
                return False
    if venv.exists():
        shutil.rmtree(venv)
    venv.parent.mkdir(parents=True, exist_ok=True)
    say(f"creating {venv} with uv's Python {PYTHON[0]}.{PYTHON[1]} (downloaded by uv if it has none)")
    proc = subprocess.run([uv, "venv", "--python", f"{PYTHON[0]}.{PYTHON[1]}", str(venv)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        lines = [ln.strip() for ln in proc.stderr.strip().splitlines() if ln.strip()] or ["?"]
        say(f"uv cannot provide Python {PYTHON[0]}.{PYTHON[1]}: {' / '.join(lines[:1] + lines[-1:])}")
        return False
    return _pip_install([uv, "pip", "install", "-q", "--python", str(venv_python(venv))], venv)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--venv", help=f"where the venv lives (default: $HAIRUSD_BPY_VENV or {DEFAULT_VENV})")
    parser.add_argument("--python", help="a Python 3.11 to build the venv with (default: this one if 3.11, "
                                         "else python3.11 on PATH)")
    parser.add_argument("--system-libs", action="store_true",
                        help="as root with apt-get: install the X11/OpenGL libraries import bpy needs")
    parser.add_argument("--force", action="store_true", help="rebuild the venv even if it is ready")
    args = parser.parse_args(argv)
    venv = venv_dir(args.venv)
    python_in_venv = venv_python(venv)
    t0 = time.perf_counter()
    info, err = None, ""
    if python_in_venv.exists() and not args.force:
        info, err = check_import(python_in_venv)
        if info and ready(venv):
            say(f"ready: bpy {info['bpy']}, numpy {info['numpy']}, Python {info['python']} in {venv} "
                f"(checked in {time.perf_counter() - t0:.1f} s)")
            print(python_in_venv)
            return 0
        (venv / STAMP).unlink(missing_ok=True)
    # a venv whose only trouble is missing system libraries is kept (a rerun after installing them is fast)
    if args.force or not python_in_venv.exists() or (info is None and not missing_libraries(err)):
        python = find_python(args.python)
        ok = create(venv, python) if python else create_with_uv(venv)
        if not ok:
            shutil.rmtree(venv, ignore_errors=True)
            if python is None:
                say(f"bpy {BPY_VERSION} needs Python {PYTHON[0]}.{PYTHON[1]}: this is Python "
                    f"{sys.version.split()[0]}, there is no python{PYTHON[0]}.{PYTHON[1]} on PATH and uv could "
                    "not fetch one; install it or pass --python")
            return 1
        info, err = check_import(python_in_venv)
    libs = missing_libraries(err) if info is None else []
    if libs:
        if args.system_libs and install_system_libs(libs):
            info, err = check_import(python_in_venv)
        elif not args.system_libs:
            packages = sorted(set(DEBIAN_PACKAGES.values()))
            say(f"import bpy needs {', '.join(libs)} (bpy links, on Debian/Ubuntu: {' '.join(packages)}): "
                "install them, or rerun with --system-libs as root")
    if info is None:
        last = err.strip().splitlines()[-1] if err.strip() else "no output"
        say(f"bpy is not usable in {venv}: import bpy fails: {last}")
        return 1
    if info.get("bpy") != BPY_VERSION:
        say(f"the venv has bpy {info.get('bpy')}, not {BPY_VERSION}")
        return 1
    (venv / STAMP).write_text(json.dumps({**info, "size_mib": round(dir_size(venv) / 2**20)}, indent=2))
    say(f"ready: bpy {info['bpy']}, numpy {info['numpy']}, Python {info['python']} in {venv} "
        f"({time.perf_counter() - t0:.0f} s)")
    print(python_in_venv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
