"""skillblend_sim: the MuJoCo UR5e cell, the driver's sim backend and a simulated operator.

Importing this package changes nothing (no environment variables are set). MuJoCo picks its
OpenGL backend from ``MUJOCO_GL`` when it is first imported, so the programs that render choose
it before that, through :func:`skillblend_sim.gl.configure`: the driver (``glfw`` for the live
viewer), the study's offscreen rendering (``egl``), and ``tools/env.sh`` (``egl``).
"""
