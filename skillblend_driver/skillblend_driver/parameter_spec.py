"""Node parameters as data: one declaration per parameter, with type, range and meaning.

Every node module lists its parameters once, as a tuple of :class:`Param`; the node declares them
through :func:`skillblend_driver.node_parameters.declare` (typed rclpy descriptors with
``FloatingPointRange`` / ``IntegerRange``, so rclpy itself refuses an out-of-range value) and the
node's ``config/<node>.yaml`` mirrors the defaults (a test fails when they disagree). What a range
cannot say (string choices, array lengths, element ranges) is :meth:`Param.problem`.

ROS-free: numbers, strings and lists only.
"""
import dataclasses
import math

import yaml


@dataclasses.dataclass(frozen=True)
class Param:
    """One node parameter.

    Attributes
    ----------
    name : str
        Dotted ROS name (``dmp.n_basis``), nested groups in the YAML file.
    default : bool, int, float, str or list of one of them
        The default; its Python type is the parameter's type (``1.0`` is a double, ``1`` an integer).
    description : str
        Meaning with the unit in brackets (``[rad]``, ``[1]`` for counts and ratios).
    range : tuple of two numbers, optional
        Inclusive ``(low, high)``; for a scalar it goes into the descriptor, for a list it bounds
        every element (checked by :meth:`problem`).
    choices : tuple, optional
        The allowed values of a string parameter.
    length : int, optional
        The required length of a list parameter.
    dynamic : bool
        May change while the node runs (else the descriptor is read-only).
    """

    name: str
    default: object
    description: str
    range: tuple | None = None
    choices: tuple | None = None
    length: int | None = None
    dynamic: bool = False

    def __post_init__(self):
        reason = self.problem(self.default)
        if reason:
            raise ValueError(f'default of {reason}')

    @property
    def is_list(self):
        """True for an array parameter."""
        return isinstance(self.default, (list, tuple))

    def problem(self, value):
        """Why ``value`` is not allowed for this parameter, or None. Types are rclpy's to check."""
        values = list(value) if self.is_list else [value]
        if self.length is not None and len(values) != self.length:
            return f'{self.name}: needs {self.length} values, got {len(values)}'
        if self.choices is not None and any(v not in self.choices for v in values):
            return f'{self.name}: {value!r} is not one of {list(self.choices)}'
        if self.range is not None:
            low, high = self.range
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    continue
                if not (math.isfinite(v) and low <= v <= high):
                    return f'{self.name}: {v!r} is outside [{low}, {high}]'
        return None


def by_name(params):
    """``{name: Param}``; raises ValueError on a repeated name."""
    table = {}
    for p in params:
        if p.name in table:
            raise ValueError(f'parameter {p.name!r} declared twice')
        table[p.name] = p
    return table


def defaults(params):
    """``{name: default}`` of a parameter table (lists as lists)."""
    return {p.name: list(p.default) if p.is_list else p.default for p in params}


def flatten(tree, prefix=''):
    """Nested YAML groups -> ``{'group.name': value}``."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def yaml_parameters(path, node_name):
    """The ``<node_name>: ros__parameters:`` block of a parameter file, flattened.

    Raises
    ------
    ValueError
        When the file has no such block.
    """
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f) or {}
    try:
        tree = data[node_name]['ros__parameters']
    except (KeyError, TypeError) as exc:
        raise ValueError(f'{path}: no {node_name}: ros__parameters: block') from exc
    return flatten(tree)
