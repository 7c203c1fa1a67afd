"""The study's animations and frames, rendered in a background process while the study runs on.

Offscreen rendering (MuJoCo on EGL, software rasterised on a machine without a GPU) took 44-48 s
of the demo after the last run. Each animation is now handed to one worker process as soon as its
run has been recorded, and the frames once the last run is: the worker renders while the later
runs execute, on the CPU they leave idle. :meth:`BackgroundRenderer.collect` waits for what is
still rendering.

A render that fails, or a worker that dies, leaves its reason in the report entry
(``animation_note``, ``meta['frames_note']``) and fails nothing. The worker is a spawned process:
nothing of the study's ROS state is inherited, and MuJoCo's GL back end is chosen there before
MuJoCo is imported.
"""
import concurrent.futures
import multiprocessing
import time

from skillblend_bringup import study_media


class _Printer:
    """Progress lines of the worker, marked as such (they interleave with the study's own)."""

    def say(self, text):
        print(f'[render] {text.strip()}', flush=True)


def _timed(function, *args):
    """In the worker: (``function(*args)``, its wall-clock time [s])."""
    started = time.monotonic()
    return function(*args), time.monotonic() - started


class BackgroundRenderer:
    """One worker process rendering the study's media; use as a context manager."""

    def __init__(self, out, progress):
        self.out, self.progress = out, progress
        self._pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=1, mp_context=multiprocessing.get_context('spawn'))
        self._animations = []  # (entry, future)
        self._frames = None

    def animate(self, entry):
        """Render ``entry``'s recorded run if it is one of :data:`study_media.ANIMATED`."""
        if entry['name'] not in study_media.ANIMATED:
            return
        if not entry.get('states_file'):
            entry['animation_note'] = 'No animation: the run was not executed, so no states were recorded.'
            return
        future = self._pool.submit(_timed, study_media.animate, self.out, dict(entry), _Printer())
        self._animations.append((entry, future))
        self.progress.say(f'animation of {entry["name"]}: rendering in the background')

    def frames(self, experiments, configurations):
        """Render the cell's frames along the last executed run of ``experiments``."""
        last = next((e for e in reversed(experiments) if e.get('executed_file')), None)
        if last is not None:
            self._frames = self._pool.submit(_timed, study_media.frames, self.out, last['executed_file'],
                                             configurations)

    def collect(self, results):
        """Wait for every render; put its paths, or why it is missing, into ``results``.

        ``results['meta']['render_seconds']``: the worker's time for all renders [s].
        """
        meta = results['meta']
        meta.setdefault('render_seconds', 0.0)
        for entry, future in self._animations:
            try:
                (entry['animation'], entry['animation_frames']), seconds = future.result()
                meta['render_seconds'] += seconds
                self.progress.say(f'animation of {entry["name"]}: {entry["animation_frames"]} frames in '
                                  f'{seconds:.1f} s ({entry["animation"]})')
            except Exception as exc:
                entry['animation_note'] = f'No animation: rendering failed: {exc!r}'
                self.progress.say(f'{entry["name"]}: {entry["animation_note"]}')
        self._animations = []
        if self._frames is not None:
            try:
                meta['frames'], seconds = self._frames.result()
                meta['render_seconds'] += seconds
            except Exception as exc:
                meta['frames_note'] = f'Frames were not rendered: {exc!r}'
                self.progress.say(meta['frames_note'])
            self._frames = None

    def close(self):
        """Stop the worker; renders not yet started are dropped."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
