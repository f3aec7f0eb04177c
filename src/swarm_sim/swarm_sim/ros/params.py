"""Typed, described ROS parameters: one spec serves ``declare_parameter`` and ``--help``."""

from dataclasses import dataclass
import difflib
from importlib.metadata import entry_points
import re
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import yaml

from swarm_sim.core.resources import scenario_path
from swarm_sim.core.scenario import load_scenario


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
    """Declare ``params`` on ``node``; return their validated values as a dict.

    A value of the wrong type or out of range (from ``--params-file``, ``-p`` or
    ``parameter_overrides``) raises ConfigError naming the node, the parameter and what it takes.
    """
    fqn = node.get_fully_qualified_name()
    values = {}
    for param in params:
        override = getattr(node, '_parameter_overrides', {}).get(param.name)
        if override is not None:
            mismatch = type_mismatch(param, override.value)
            if mismatch:
                raise ConfigError(f'{fqn}: {mismatch} (see --help)')
            try:   # before rclpy's own range check, whose message is long and cryptic
                param.check(override.value)
            except ConfigError as error:
                raise ConfigError(f'{fqn}: {error} (see --help)') from None
        try:
            value = node.declare_parameter(param.name, param.default,
                                           param.descriptor()).value
        except Exception as error:  # rclpy raises several types for bad overrides
            raise ConfigError(f'{fqn}: parameter {param.name}: {error}') from None
        try:
            values[param.name] = param.check(value)
        except ConfigError as error:
            raise ConfigError(f'{fqn}: {error}') from None
    return values


_TYPE_WORDS = {bool: 'true or false', int: 'an integer', float: 'a float', str: 'a string'}


def type_mismatch(param, value):
    """Return why ``value`` cannot be ``param``'s value (ROS types are strict), or ''.

    As in rcl, an integer is no float: ``2`` for a float parameter is a mismatch (write 2.0).
    """
    want = type(param.default)
    if type(value) is want or want not in _TYPE_WORDS:
        return ''
    hint = ''
    if want is float and type(value) is int:
        hint = f' (write {float(value)!r}, not {value})'
    given = _TYPE_WORDS.get(type(value), f'a {type(value).__name__}')
    return (f'parameter {param.name}={value!r} is {given}, expected {_TYPE_WORDS[want]} like '
            f'its default {param.default!r}{hint}')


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


# -- parameters files (--ros-args --params-file FILE) ----------------------------------------


def yaml_scalar(value):
    """Return ``value`` as a YAML scalar that rcl and PyYAML both read back as that type.

    For parameters files and for ``-p NAME:=VALUE`` (rcl parses that value as YAML too).
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        if 'e' in text and '.' not in text.split('e')[0]:   # 1e-06: a string to PyYAML
            mantissa, exponent = text.split('e')
            text = f'{mantissa}.0e{exponent}'
        return text
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    raise ValueError(f'no YAML scalar for {value!r} (a bool, int, float or string)')



#: Parameters that rclpy declares on every node itself.
RCLPY_PARAMS = ('use_sim_time', 'start_type_description_service')

_TOKEN = re.compile(r'\*\*?|[A-Za-z_][A-Za-z0-9_]*')


class _RclLoader(yaml.SafeLoader):
    """PyYAML's safe loader, reading ``1e6`` as the float that rcl's parser makes of it."""


_RclLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def read_params_file(path):
    """Return the sections of a ROS parameters file as ``[(pattern, {name: value})]``.

    ``pattern`` is the section's node name, wildcards kept (``/**/pid``, ``/drone0/*``), with
    the leading ``/`` that rcl adds; nested namespaces (``drone0: pid: ros__parameters:``) are
    joined; nested parameter maps become dotted names. Raises ConfigError (one line) for a file
    that is missing or is not in the ``/node_name: ros__parameters:`` layout.
    """
    try:
        with open(path) as f:
            data = yaml.load(f, Loader=_RclLoader)
    except OSError as error:
        raise ConfigError(f'cannot read parameters file {path}: {error.strerror}') from None
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark is not None else ''
        raise ConfigError(f'parameters file {path} is not valid YAML{where}: '
                          f'{getattr(error, "problem", None) or error}') from None
    layout = ("give '/NODE_NAME:' sections holding 'ros__parameters:' maps, e.g. "
              "'/**/pid: {ros__parameters: {max_speed: 1.5}}'")
    if not isinstance(data, dict) or not data:
        raise ConfigError(f'parameters file {path} holds no node sections: {layout}')
    sections = []

    def walk(prefix, mapping):
        for key, value in mapping.items():
            key = str(key)
            if key == 'ros__parameters':
                if not isinstance(value, dict):
                    raise ConfigError(f"parameters file {path}: 'ros__parameters' of "
                                      f"'{prefix or '/'}' is not a map of parameters")
                sections.append((prefix, _flatten('', value)))
                continue
            if not isinstance(value, dict):
                where = f"section '{prefix}' holds {key!r} outside" if prefix else \
                    f'{key!r} is not a node section with'
                raise ConfigError(f"parameters file {path}: {where} 'ros__parameters': {layout}")
            name = f'{prefix}/{key.strip("/")}'
            tokens = name.strip('/').split('/')
            if not all(_TOKEN.fullmatch(token) for token in tokens):
                raise ConfigError(f'parameters file {path}: section {key!r} is not a node name: '
                                  "use names, '*' for one name and '**' for any names, "
                                  "e.g. '/**/pid' or '/drone0/*'")
            walk(name, value)

    walk('', data)
    return sections


def _flatten(prefix, mapping):
    flat = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):   # nested parameter names: a: {b: 1} is a.b
            flat.update(_flatten(f'{name}.', value))
        else:
            flat[name] = value
    return flat


def section_matches(pattern, fqn):
    """Whether the section ``pattern`` applies to node ``fqn``, as rcl matches them.

    ``*`` stands for one name, ``**`` for any number (none included): ``/**/pid`` matches
    ``/pid`` and ``/drone0/pid``, ``/*`` only nodes in the root namespace.
    """
    parts = []
    for token in pattern.strip('/').split('/'):
        parts.append({'**': '(?:/[^/]+)*', '*': '/[^/]+'}.get(token, '/' + re.escape(token)))
    return re.fullmatch(''.join(parts), fqn) is not None


def names_node(pattern):
    """Whether the section ``pattern`` names its node (its last name is no wildcard)."""
    return not pattern.rstrip('/').rsplit('/', 1)[-1].startswith('*')


def ros_params_files(argv):
    """Return the files given as ``--params-file FILE`` in the ``--ros-args`` of ``argv``."""
    files, in_ros_args = [], False
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros_args = True
        elif arg == '--' and in_ros_args:
            in_ros_args = False
        elif in_ros_args and arg == '--params-file' and i + 1 < len(argv):
            files.append(argv[i + 1])
    return files


def stack_parameter_names():
    """Return the names that some node of the installed stack declares (and rclpy's own).

    The node classes come from the ``swarm_stack.nodes`` entry points; loading them imports
    their packages (the GNN's: torch), so this runs only for a parameter no node declares.
    """
    names = set(RCLPY_PARAMS)
    for ep in entry_points(group='swarm_stack.nodes'):
        try:
            names.update(param.name for param in ep.load().PARAMS)
        except (ImportError, AttributeError):
            continue   # a broken plug-in: its own start says so
    return names


def check_given(fqn, params, declared, given, sections, stack_names=stack_parameter_names):
    """Raise ConfigError (one line) for a parameter given to node ``fqn`` that it ignores.

    ``params``: the node's Params (for the message); ``declared``: every name it declares
    (rclpy's own included); ``given``: the names it was given (``--params-file``, ``-p``,
    ``parameter_overrides``); ``sections``: ``[(file, pattern, values)]`` of the parameters
    files. A name the node does not declare is an error when it comes from a section that names
    this node (``/drone0/pid``, ``/**/pid``), from ``-p``, or when no node of the stack declares
    it; from a wildcard section (``/**``, ``/drone0/*``) it belongs to another kind of node and
    is ignored, as ROS does.
    """
    problems = []
    matching = [(file, pattern, values) for file, pattern, values in sections
                if section_matches(pattern, fqn)]
    for name in sorted(set(given) - set(declared)):
        found = [(file, pattern) for file, pattern, values in matching if name in values]
        named = [(file, pattern) for file, pattern in found if names_node(pattern)]
        if named:
            problems.append((name, f"in section '{named[0][1]}' of --params-file "
                                   f'{named[0][0]}'))
        elif not found:
            problems.append((name, 'given with -p'))
        elif name not in stack_names():
            problems.append((name, f"in section '{found[0][1]}' of --params-file "
                                   f'{found[0][0]}, and no node of the stack declares it'))
    if not problems:
        return
    names = [param.name for param in params]
    name, source = problems[0]
    close = difflib.get_close_matches(name, names, n=1)
    more = f' (and {", ".join(repr(p[0]) for p in problems[1:])})' if problems[1:] else ''
    raise ConfigError(
        f"{fqn}: unknown parameter '{name}' {source}{more}; "
        + (f"did you mean '{close[0]}'? " if close else '')
        + f'its parameters are: {", ".join(names)} (see --help)')


def check_overrides(node, params_files=()):
    """Raise ConfigError if ``node`` was given a parameter it ignores (see :func:`check_given`).

    Call it once the node has declared all its parameters; ``params_files`` are the files of
    its ``--params-file`` arguments (:func:`ros_params_files`).
    """
    sections = [(file, pattern, values) for file in params_files
                for pattern, values in read_params_file(file)]
    given = getattr(node, '_parameter_overrides', {})   # rclpy's resolved overrides
    declared = [name for name in given if node.has_parameter(name)]
    check_given(node.get_fully_qualified_name(), getattr(node, 'PARAMS', ()), declared, given,
                sections)


def load_node_scenario(name_or_path, n_drones=0, clock='', seed=-1, duration_s=0.0,
                       lockstep_timeout_s=0.0):
    """Load a scenario by name or path with the overrides nodes and tools accept.

    Zero, empty or negative values keep the file's setting. Raises ConfigError (one line).
    """
    overrides = {}
    if n_drones:
        overrides['n_drones'] = int(n_drones)
    if clock:
        overrides['clock'] = clock
    if seed >= 0:
        overrides['seed'] = int(seed)
    if duration_s > 0:
        overrides['duration_s'] = float(duration_s)
    if lockstep_timeout_s > 0:
        overrides['lockstep_timeout_s'] = float(lockstep_timeout_s)
    try:
        return load_scenario(scenario_path(name_or_path), overrides)
    except (FileNotFoundError, ValueError) as error:
        raise ConfigError(str(error)) from None
