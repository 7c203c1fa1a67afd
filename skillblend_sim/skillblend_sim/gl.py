"""Choosing MuJoCo's OpenGL backend (``MUJOCO_GL``) for a program, before MuJoCo is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported: ``egl`` (headless offscreen
rendering, the reports), ``osmesa`` (software, headless), ``glfw`` (a window on a display: the
interactive viewer needs it; with ``egl`` its window gets no GL context). Importing MuJoCo with
``MUJOCO_GL`` naming a backend whose library is missing fails inside PyOpenGL (an AttributeError,
not an ImportError), which would take the whole simulation down for want of rendering; so
:func:`configure` switches GL off in that case and remembers why, and
:class:`skillblend_sim.render.Renderer` raises a clear error naming it.

Nothing here runs on import: entry points call :func:`configure` (the driver's sim backend
factory, the study's rendering step); ``tools/env.sh`` exports ``MUJOCO_GL=egl`` for everything
run through it.
"""
import ctypes.util
import os
import sys

#: Headless offscreen rendering: the default when the caller chose no backend.
OFFSCREEN = 'egl'
#: The interactive viewer's backend (a GLFW window on an X or Wayland display).
WINDOW = 'glfw'
#: backend -> (library name for ctypes.util.find_library, Debian packages that provide it)
LIBRARIES = {'egl': ('EGL', 'libegl1 and libgl1-mesa-dri'), 'osmesa': ('OSMesa', 'libosmesa6')}

_problem = None


def missing_library(backend):
    """Why ``backend``'s GL library cannot be loaded here, or None when it can (or needs none)."""
    backend = (backend or '').lower().strip()
    if backend in LIBRARIES and ctypes.util.find_library(LIBRARIES[backend][0]) is None:
        library, packages = LIBRARIES[backend]
        return f'MUJOCO_GL={backend} but lib{library} is not installed (apt-get install {packages})'
    return None


def configure(backend=None):
    """Set ``MUJOCO_GL`` for this process; call before anything imports ``mujoco``.

    Parameters
    ----------
    backend : str, optional
        ``'glfw'`` (:data:`WINDOW`) for the interactive viewer, ``'egl'``, ``'osmesa'``; None keeps
        the caller's ``MUJOCO_GL`` or sets :data:`OFFSCREEN`.

    Returns
    -------
    str or None
        Why rendering is off (its library is missing: kept for :func:`problem`), or that MuJoCo was
        already imported with another backend (nothing changed), or None.
    """
    global _problem
    if backend is None:
        backend = os.environ.get('MUJOCO_GL') or OFFSCREEN
    backend = backend.lower().strip()
    if 'mujoco' in sys.modules:
        # Too late to choose: MuJoCo runs with what it was imported with (the renderer then
        # reports its own failure, if any); say so without blocking rendering that may work.
        current = os.environ.get('MUJOCO_GL', '')
        return None if current == backend else (
            f'MuJoCo was imported with MUJOCO_GL={current or "(unset)"} before {backend} was chosen')
    _problem = missing_library(backend)
    os.environ['MUJOCO_GL'] = 'disable' if _problem else backend
    return _problem


def problem():
    """Why rendering is off in this process (see :func:`configure`), or None."""
    if _problem is None and os.environ.get('MUJOCO_GL', '').lower() in ('disable', 'disabled', 'off'):
        return 'MUJOCO_GL is "disable"'
    return _problem
