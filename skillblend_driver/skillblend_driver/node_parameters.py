"""Declare a node's :class:`~skillblend_driver.parameter_spec.Param` table on an rclpy node.

Descriptors carry the type, the description, read-only-ness and, for numbers, the range, so
rclpy itself refuses an out-of-range value (at start-up from ``--ros-args -p`` or a params file,
and at run time through ``set_parameters``). What a range cannot say (choices, list lengths,
element ranges) is checked by an on-set callback with the same effect.
"""
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from skillblend_driver.parameter_spec import by_name


def descriptor(param):
    """The rclpy ``ParameterDescriptor`` of one :class:`Param`."""
    d = ParameterDescriptor(description=param.description, read_only=not param.dynamic)
    extra = []
    if param.choices is not None:
        extra.append(f'one of {list(param.choices)}')
    if param.length is not None:
        extra.append(f'{param.length} values')
    if param.range is not None:
        low, high = param.range
        if param.is_list:
            extra.append(f'each in [{low}, {high}]')
        elif isinstance(param.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        elif isinstance(param.default, int) and not isinstance(param.default, bool):
            d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
    if extra:
        d.additional_constraints = '; '.join(extra)
    return d


def declare(node, params):
    """Declare every parameter of ``params`` on ``node``; return ``{name: value}``.

    Raises
    ------
    SystemExit
        With the node name, the parameter and the reason, when a given value is refused (the
        process ends with that message instead of a traceback).
    """
    table = by_name(params)

    def check(changed):
        for parameter in changed:
            spec = table.get(parameter.name)
            reason = spec.problem(parameter.value) if spec is not None else None
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
    values = {}
    for p in params:
        try:
            values[p.name] = node.declare_parameter(p.name, p.default, descriptor(p)).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise SystemExit(f'{node.get_name()}: parameter refused: {exc}') from exc
    return values
