"""The live viewer: MuJoCo's interactive viewer (passive mode) on a running simulation.

:func:`open_viewer` opens ``mujoco.viewer.launch_passive`` on the backend's own ``MjModel`` /
``MjData``; the simulation keeps stepping them and calls :meth:`LiveViewer.sync` once per control
period, which hands the state to the viewer at most :data:`SYNC_RATE` times a second (wall clock:
a display needs no more, and a sync copies the whole state under the viewer's lock). The
operator's push on the tool (the external wrench) is drawn as an arrow from the flange.

The viewer needs a display (``DISPLAY`` or ``WAYLAND_DISPLAY``) and MuJoCo imported with
``MUJOCO_GL=glfw`` (:func:`skillblend_sim.gl.configure`); where either is missing,
:func:`open_viewer` returns no viewer and the reason, and the simulation runs on without it.
"""
import os
import threading
import time

import mujoco
import numpy as np

from skillblend_sim import gl

#: Maximum wall-clock rate of the state hand-over to the viewer [Hz].
SYNC_RATE = 30.0
#: Arrow length per newton of the drawn push [m/N], and the longest arrow drawn [m].
ARROW_SCALE = 0.01
ARROW_MAX_LENGTH = 0.4
#: Pushes weaker than this are not drawn [N].
ARROW_MIN_FORCE = 0.2
#: Arrow colour (RGBA; magenta, a colour the cell has nowhere else) and shaft width [m].
ARROW_RGBA = (1.0, 0.0, 1.0, 1.0)
ARROW_WIDTH = 0.012


def display_problem(environ=None):
    """Why no window can be opened here (no display, or MuJoCo's GL is not GLFW), or None."""
    environ = os.environ if environ is None else environ
    if not (environ.get('DISPLAY') or environ.get('WAYLAND_DISPLAY')):
        return 'no display (DISPLAY and WAYLAND_DISPLAY are not set)'
    backend = environ.get('MUJOCO_GL', '').lower()
    if backend not in ('', gl.WINDOW):
        return f'MuJoCo uses MUJOCO_GL={backend}; the viewer needs {gl.WINDOW} (set before mujoco is imported)'
    return None


def arrow_geometry(flange_position, force):
    """Start and end [m] of the arrow drawn for ``force`` [N] at ``flange_position``, or None if too weak.

    Parameters
    ----------
    flange_position : array_like, shape (3,)
        Where the push acts [m], world (= base) frame.
    force : array_like, shape (3,)
        The push [N], world frame; the arrow points along it, :data:`ARROW_SCALE` m per N,
        at most :data:`ARROW_MAX_LENGTH`.
    """
    force = np.asarray(force, dtype=float)
    magnitude = float(np.linalg.norm(force))
    if not np.isfinite(magnitude) or magnitude < ARROW_MIN_FORCE:
        return None
    start = np.asarray(flange_position, dtype=float)
    length = min(ARROW_SCALE * magnitude, ARROW_MAX_LENGTH)
    return start, start + force / magnitude * length


class LiveViewer:
    """A passive viewer window on ``model``/``data`` (use :func:`open_viewer`).

    Parameters
    ----------
    handle : mujoco.viewer.Handle
        From ``mujoco.viewer.launch_passive``.
    thread : threading.Thread or None
        The viewer's UI thread (joined on :meth:`close`, so the process exits cleanly).
    flange_site : int
        Site id the push arrow starts at.
    clock : callable
        Wall clock [s] that limits the sync rate.
    """

    def __init__(self, handle, thread, flange_site, clock=time.monotonic):
        self._handle = handle
        self._thread = thread
        self._flange = flange_site
        self._clock = clock
        self._next_sync = 0.0
        self.syncs = 0

    @property
    def running(self):
        """False once the window was closed (by the user or :meth:`close`)."""
        return self._handle is not None and self._handle.is_running()

    def sync(self, data, external_force=None):
        """Show ``data``'s state, with ``external_force`` [N] (shape (3,), world) as an arrow at the flange.

        Cheap when called every control period: hands over at most :data:`SYNC_RATE` times a second.
        Returns True when the state was handed over.
        """
        now = self._clock()
        if now < self._next_sync or not self.running:
            return False
        self._next_sync = now + 1.0 / SYNC_RATE
        with self._handle.lock():
            scene = self._handle.user_scn
            scene.ngeom = 0
            arrow = None if external_force is None else arrow_geometry(data.site_xpos[self._flange], external_force)
            if arrow is not None and scene.maxgeom > 0:
                geom = scene.geoms[0]
                mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9),
                                    np.asarray(ARROW_RGBA, dtype=np.float32))
                mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, ARROW_WIDTH, arrow[0], arrow[1])
                scene.ngeom = 1
        self._handle.sync()
        self.syncs += 1
        return True

    def close(self):
        """Close the window and wait for its thread (a viewer thread left running crashes the exit)."""
        handle, self._handle = self._handle, None
        if handle is not None:
            handle.close()
        if self._thread is not None:
            self._thread.join(timeout=5.0)


def open_viewer(model, data, flange_site, show_ui=False):
    """Open the live viewer on ``model``/``data``.

    Parameters
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
        The simulation's own state (the viewer reads it on :meth:`LiveViewer.sync`).
    flange_site : int
        Site id of the flange (where the push arrow starts).
    show_ui : bool
        Show MuJoCo's side panels.

    Returns
    -------
    viewer : LiveViewer or None
    problem : str or None
        Why no viewer was opened (no display, wrong GL backend, or the launch failed).
    """
    problem = display_problem()
    if problem:
        return None, problem
    try:
        import mujoco.viewer
    except (ImportError, RuntimeError) as exc:  # no glfw library
        return None, f'mujoco.viewer is not available: {exc}'
    before = set(threading.enumerate())
    try:
        handle = mujoco.viewer.launch_passive(model, data, show_left_ui=show_ui, show_right_ui=show_ui)
    except Exception as exc:
        return None, f'the viewer could not open a window: {exc}'
    started = [t for t in threading.enumerate() if t not in before]
    viewer = LiveViewer(handle, started[0] if started else None, flange_site)
    if not handle.is_running():
        viewer.close()
        return None, 'the viewer window closed at once (no usable display?)'
    return viewer, None
