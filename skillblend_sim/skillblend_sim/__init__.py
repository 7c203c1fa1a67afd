"""skillblend_sim: the MuJoCo UR5e cell, the driver's sim backend and a simulated operator.

Importing MuJoCo with ``MUJOCO_GL`` naming a GL backend whose library is missing fails inside
PyOpenGL (an AttributeError, not an ImportError), which would take the whole simulation down for
want of rendering. So before anything imports MuJoCo, a missing EGL/OSMesa library switches MuJoCo's
GL off; the simulation runs and :class:`skillblend_sim.render.Renderer` raises a clear
RenderingUnavailableError naming :data:`GL_PROBLEM`.
"""
import ctypes.util
import os

#: Why offscreen rendering is off, or None when the configured GL library was found.
GL_PROBLEM = None

# Headless rendering by default; a caller that chose a backend (glfw, osmesa) keeps it.
os.environ.setdefault('MUJOCO_GL', 'egl')
_GL_LIBRARIES = {'egl': ('EGL', 'libegl1 and libgl1-mesa-dri'), 'osmesa': ('OSMesa', 'libosmesa6')}
_backend = os.environ.get('MUJOCO_GL', '').lower().strip()
if _backend in _GL_LIBRARIES and ctypes.util.find_library(_GL_LIBRARIES[_backend][0]) is None:
    GL_PROBLEM = (f'MUJOCO_GL={_backend} but lib{_GL_LIBRARIES[_backend][0]} is not installed '
                  f'(apt-get install {_GL_LIBRARIES[_backend][1]})')
    os.environ['MUJOCO_GL'] = 'disable'
