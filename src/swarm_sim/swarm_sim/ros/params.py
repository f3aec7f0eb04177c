"""Typed, described ROS parameters: one spec serves ``declare_parameter`` and ``--help``."""

from dataclasses import dataclass
import re
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)


class ConfigError(ValueError):
    """Bad configuration given to a node or tool; its message is one line for the user."""


@dataclass(frozen=True)
class Param:
    """A parameter: name, default (its type is the parameter's type), meaning, valid range."""

    name: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple = ()
    read_only: bool = True

    def descriptor(self):
        """Return the ``ParameterDescriptor`` that describes this parameter to ROS tools."""
        text = self.description
        if self.choices:
            text += f' (one of: {", ".join(map(str, self.choices))})'
        descriptor = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.min is not None and self.max is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.min), to_value=int(self.max), step=0)]
            elif isinstance(self.default, float):
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(self.min), to_value=float(self.max),
                                       step=0.0)]
        return descriptor

    def check(self, value):
        """Return ``value`` if valid for this parameter, else raise ConfigError."""
        if self.choices and value not in self.choices:
            raise ConfigError(f'parameter {self.name}={value!r} is not one of '
                              f'{", ".join(map(str, self.choices))}')
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if value != value:
                raise ConfigError(f'parameter {self.name} is NaN')
            if self.min is not None and value < self.min:
                raise ConfigError(f'parameter {self.name}={value} is below its minimum {self.min}')
            if self.max is not None and value > self.max:
                raise ConfigError(f'parameter {self.name}={value} is above its maximum {self.max}')
        return value


def declare(node, params):
    """Declare ``params`` on ``node``; return their validated values as a dict."""
    values = {}
    for param in params:
        try:
            value = node.declare_parameter(param.name, param.default,
                                           param.descriptor()).value
        except Exception as error:  # rclpy raises several types for bad overrides
            raise ConfigError(f'parameter {param.name}: {error}') from None
        values[param.name] = param.check(value)
    return values


def validating_callback(params, apply):
    """Return an ``on_set_parameters`` callback that checks ranges, then calls ``apply``.

    ``apply(changes)`` receives ``{name: value}`` of the accepted parameters of this spec.
    """
    by_name = {param.name: param for param in params}

    def callback(parameters):
        changes = {}
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            try:
                changes[parameter.name] = spec.check(parameter.value)
            except ConfigError as error:
                return SetParametersResult(successful=False, reason=str(error))
        if changes:
            apply(changes)
        return SetParametersResult(successful=True)

    return callback


def help_text(prog, description, params):
    """Return a ``--help`` text listing the node's parameters."""
    lines = [f'usage: ros2 run {prog} [--ros-args -p NAME:=VALUE ... '
             f'[--params-file FILE] [-r __ns:=/droneI]]', '', description, '', 'parameters:']
    for param in params:
        bounds = ''
        if param.min is not None or param.max is not None:
            bounds = f' [{param.min if param.min is not None else ""}, ' \
                     f'{param.max if param.max is not None else ""}]'
        choices = f' {{{", ".join(map(str, param.choices))}}}' if param.choices else ''
        dynamic = '' if param.read_only else ', settable at run time'
        lines.append(f'  {param.name} ({type(param.default).__name__}, default '
                     f'{param.default!r}{bounds}{choices}{dynamic})')
        lines.append(f'      {param.description}')
    return '\n'.join(lines)


# -- the parameters the per-drone nodes share, declared once ---------------------------------

DRONE_ID = Param('drone_id', -1, 'id of this drone; -1 takes it from the namespace /drone<i>',
                 -1, 10_000)
CLOCK = Param('clock', 'lockstep', 'clock mode of the simulator',
              choices=('lockstep', 'realtime'))
PID_HZ = Param('pid_hz', 40, 'PID rate [Hz] (the rate of odom and /swarm/states)', 1, 10_000)
CTRL_HZ = Param('ctrl_hz', 5, 'controller rate [Hz]; must divide pid_hz', 1, 1_000)
#: drone_id, clock, pid_hz, ctrl_hz: the PID and controller nodes' common head.
DRONE_PARAMS = [DRONE_ID, CLOCK, PID_HZ, CTRL_HZ]


def drone_id_from(node, configured):
    """Return the drone id: ``configured`` if >= 0, else parsed from the namespace /drone<i>."""
    if configured >= 0:
        return configured
    match = re.fullmatch(r'/drone(\d+)', node.get_namespace())
    if not match:
        raise ConfigError(f'cannot tell the drone id from namespace {node.get_namespace()!r}: '
                          'run with -r __ns:=/drone<i> or -p drone_id:=<i>')
    return int(match.group(1))


def check_rates(pid_hz, ctrl_hz):
    """Raise ConfigError unless ``ctrl_hz`` divides ``pid_hz`` and both periods are whole ns."""
    for name, rate in (('pid_hz', pid_hz), ('ctrl_hz', ctrl_hz)):
        if 1_000_000_000 % rate:
            raise ConfigError(f'{name}={rate} has no whole-nanosecond period: use a rate that '
                              'divides 1e9 (e.g. 40, 50, 100, 200, 250)')
    if pid_hz % ctrl_hz:
        raise ConfigError(f'ctrl_hz={ctrl_hz} does not divide pid_hz={pid_hz}: choose rates '
                          'whose ratio is an integer (defaults 40 and 5)')
