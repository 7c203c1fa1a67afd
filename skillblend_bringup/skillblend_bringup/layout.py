"""Where a skillblend data tree keeps things, and the node parameters that share it.

One data folder serves the recorder (``demos/``) and the lfd node (``skills/``, demos read from
the whole tree), so that what is taught can be learned without copying.
"""
import pathlib


def data_layout(data_dir):
    """Absolute paths of a data tree: ``data_dir``, ``skill_dir`` and ``demo_dir``."""
    data_dir = pathlib.Path(data_dir).resolve()
    return {'data_dir': data_dir, 'skill_dir': data_dir / 'skills', 'demo_dir': data_dir / 'demos'}


def node_parameters(data_dir, backend='sim', robot_ip='', real_time=True, object_a_offset=(0.0, 0.0, 0.0)):
    """Parameters of each node for ``skillblend up``, by node name (one data tree shared by recorder and lfd).

    ``object_a_offset`` [m] moves object A in the sim cell (and the operator's taught path with it).
    """
    layout = data_layout(data_dir)
    driver = {'backend': backend, 'sim.real_time': real_time,
              'sim.object_a_offset': [float(v) for v in object_a_offset]}
    if robot_ip:
        driver['robot_ip'] = robot_ip
    return {
        'driver': driver,
        'admittance': {},
        'recorder': {'data_dir': str(layout['demo_dir'])},
        'operator': {'object_a_offset': [float(v) for v in object_a_offset]},
        'lfd': {'data_dir': str(layout['data_dir']), 'skill_dir': str(layout['skill_dir'])},
        'blend': {},
    }
