"""Write constraints.lock: every distribution installed in the venv, from its dist-info.

The ROS wheels also ship egg-info folders (``action_msgs``...), which are not PyPI names;
only dist-info entries are real installed distributions. Run after changing requirements:
    .venv/bin/python tools/lock.py > constraints.lock
"""
import importlib.metadata

SKIP = {'pip', 'setuptools', 'wheel'}


def main():
    pins = {}
    for dist in importlib.metadata.distributions():
        if not str(getattr(dist, '_path', '')).endswith('.dist-info'):
            continue
        name = dist.metadata['Name']
        if name and name.lower() not in SKIP and not name.lower().startswith('skillblend'):
            pins[name.lower()] = dist.version
    print('# Full resolved set of the pinned requirements, used as pip constraints so that transitive')
    print('# dependencies (the bare ros-* Jazzy builds among them) stay pinned too. Made by tools/lock.py.')
    for name in sorted(pins):
        print(f'{name}=={pins[name]}')


if __name__ == '__main__':
    main()
