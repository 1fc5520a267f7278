"""Which OpenGL window VTK gets: X on a display, else EGL or OSMesa offscreen; a clear error otherwise.

VTK's Linux wheels pick the window at run time (X, then EGL, then OSMesa) and crash when none of
them can make a context. So before any window exists, without a display, probe EGL through ctypes
(eglGetDisplay + eglInitialize: cheap, and it fails cleanly where VTK would crash) and look for
libOSMesa, and tell VTK which one to use (``VTK_DEFAULT_OPENGL_WINDOW``; a value the user set wins).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

from hairusd.errors import InputError

INSTALL_HINT = ("on Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri (software EGL), "
                "or run under xvfb-run")


def has_display() -> bool:
    """Whether an X display is there to open (always on other platforms)."""
    if sys.platform != "linux":
        return True
    return bool(os.environ.get("DISPLAY")) and _x_display_opens()


def _x_display_opens() -> bool:
    try:
        x11 = ctypes.CDLL("libX11.so.6")
    except OSError:
        return False
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    dpy = x11.XOpenDisplay(None)  # $DISPLAY
    if not dpy:
        return False
    x11.XCloseDisplay(dpy)
    return True


def _egl_works() -> bool:
    """Whether EGL initialises a display the way VTK's EGL window asks for one: a device of the
    EGL_EXT_platform_device platform (what VTK tries first), else the default display."""
    try:
        lib = ctypes.CDLL("libEGL.so.1")
    except OSError:
        return False
    try:
        vp, c_int = ctypes.c_void_p, ctypes.c_int
        lib.eglGetProcAddress.restype = vp
        lib.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        lib.eglGetDisplay.restype = vp
        lib.eglGetDisplay.argtypes = [vp]
        lib.eglInitialize.restype = ctypes.c_uint
        lib.eglInitialize.argtypes = [vp, ctypes.POINTER(c_int), ctypes.POINTER(c_int)]
        lib.eglTerminate.argtypes = [vp]

        def initialises(dpy) -> bool:
            if not dpy:
                return False
            major, minor = c_int(), c_int()
            if lib.eglInitialize(dpy, ctypes.byref(major), ctypes.byref(minor)):
                lib.eglTerminate(dpy)
                return True
            return False

        query = lib.eglGetProcAddress(b"eglQueryDevicesEXT")
        get_platform = lib.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
        if query and get_platform:
            query_devices = ctypes.CFUNCTYPE(ctypes.c_uint, c_int, ctypes.POINTER(vp), ctypes.POINTER(c_int))(query)
            platform_display = ctypes.CFUNCTYPE(vp, ctypes.c_uint, vp, vp)(get_platform)
            devices = (vp * 16)()
            n = c_int(0)
            if query_devices(16, devices, ctypes.byref(n)):
                for i in range(n.value):
                    if initialises(platform_display(0x313F, devices[i], None)):  # EGL_PLATFORM_DEVICE_EXT
                        return True
        return initialises(lib.eglGetDisplay(None))  # EGL_DEFAULT_DISPLAY
    except (AttributeError, OSError):
        return False


def _osmesa_present() -> bool:
    for name in ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"):
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return ctypes.util.find_library("OSMesa") is not None


def choose_offscreen_window() -> str:
    """Sets up VTK for offscreen rendering; returns the window kind. InputError when none works."""
    chosen = os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")
    if chosen:
        return chosen
    if has_display():
        return "X (offscreen)" if sys.platform == "linux" else "native"
    if _egl_works():
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
        return "vtkEGLRenderWindow"
    if _osmesa_present():
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkOSOpenGLRenderWindow"
        return "vtkOSOpenGLRenderWindow"
    raise InputError("cannot render offscreen: no X display and neither EGL nor OSMesa "
                     f"can make an OpenGL context; {INSTALL_HINT}")


def require_display() -> None:
    if not has_display():
        raise InputError("no display for the interactive preview window (DISPLAY is not set or does not open); "
                         "use --screenshot OUT.png to render offscreen")


def is_software_renderer(capabilities: str) -> bool:
    """Whether the OpenGL renderer string names a software rasteriser."""
    for line in capabilities.splitlines():
        if "renderer string" in line.lower():
            name = line.lower()
            return any(s in name for s in ("llvmpipe", "softpipe", "swrast", "software", "swr"))
    return False
