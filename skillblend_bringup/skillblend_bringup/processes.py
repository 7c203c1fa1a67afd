"""Start skillblend nodes as processes, as ``ros2 run`` would, and stop them with SIGINT.

ROS-free: finds executables through the ament index (``<prefix>/lib/<package>/<executable>``),
so it works on a full ROS 2 install and on the PyPI install alike.
"""
import dataclasses
import os
import pathlib
import signal
import subprocess
import time

#: (package, executable) of every node ``skillblend up`` starts, in start order.
NODES = {
    'driver': ('skillblend_driver', 'driver'),
    'admittance': ('skillblend_admittance', 'admittance'),
    'recorder': ('skillblend_admittance', 'recorder'),
    'operator': ('skillblend_sim', 'operator'),
    'lfd': ('skillblend_lfd', 'lfd'),
    'blend': ('skillblend_blend', 'blend'),
}


def find_executable(package, executable):
    """Path of ``executable`` of ``package`` in the ament index (what ``ros2 run`` starts).

    Raises
    ------
    FileNotFoundError
        If the package is not on AMENT_PREFIX_PATH or has no such executable.
    """
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if not prefix:
            continue
        marker = pathlib.Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
        path = pathlib.Path(prefix) / 'lib' / package / executable
        if marker.exists() and path.exists():
            return path
    raise FileNotFoundError(f'no executable {executable!r} of package {package!r} on AMENT_PREFIX_PATH '
                            '(is the workspace built and its setup.bash sourced? `make build`)')


def parameter_arguments(parameters):
    """``--ros-args -p name:=value`` arguments for a flat dict of parameters."""
    args = []
    for name, value in parameters.items():
        args += ['-p', f'{name}:={_to_text(value)}']
    return (['--ros-args'] + args) if args else []


def _to_text(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list | tuple):
        return '[' + ','.join(_to_text(v) for v in value) + ']'
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


@dataclasses.dataclass
class NodeProcess:
    name: str
    process: subprocess.Popen
    log_path: pathlib.Path

    def alive(self):
        return self.process.poll() is None

    def tail(self, n_chars=2000):
        try:
            return self.log_path.read_text(errors='replace')[-n_chars:]
        except OSError:
            return ''


class NodeGroup:
    """A set of node processes with one log file each; stops them all (SIGINT, then SIGKILL)."""

    def __init__(self, log_dir):
        self.log_dir = pathlib.Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.nodes = {}

    def start(self, name, parameters=None, package=None, executable=None):
        package, executable = (package, executable) if package else NODES[name]
        path = find_executable(package, executable)
        env = dict(os.environ)
        # A bootstrapped parent passes this guard on; the child must re-exec with its own paths.
        env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
        log_path = self.log_dir / f'{name}.log'
        log = open(log_path, 'a')
        process = subprocess.Popen([str(path)] + parameter_arguments(parameters or {}),
                                   stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        log.close()
        self.nodes[name] = NodeProcess(name, process, log_path)
        return self.nodes[name]

    def check_alive(self):
        """Raise RuntimeError naming any node that has exited, with the end of its log."""
        for node in self.nodes.values():
            if not node.alive():
                raise RuntimeError(f'node {node.name} exited with code {node.process.returncode}; '
                                   f'end of {node.log_path}:\n{node.tail()}')

    def stop(self, name, timeout=10.0):
        node = self.nodes.pop(name, None)
        if node is None or not node.alive():
            return None if node is None else node.process.returncode
        node.process.send_signal(signal.SIGINT)
        try:
            return node.process.wait(timeout)
        except subprocess.TimeoutExpired:
            node.process.kill()
            return node.process.wait()

    def stop_all(self, timeout=10.0):
        codes = {}
        for name in reversed(list(self.nodes)):
            codes[name] = self.stop(name, timeout)
        return codes

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()


def wait_until(predicate, timeout, period=0.05):
    """Poll ``predicate`` until true or ``timeout`` [s]; return its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period)
    return predicate()
