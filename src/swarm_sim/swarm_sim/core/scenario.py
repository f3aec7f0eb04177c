"""Scenario description: the swarm, the world and the rates of one episode, loaded from YAML.

A scenario file is a mapping with the keys below (all optional; defaults are the thesis
deployment set-up).  Every problem is reported as one ``ValueError`` whose message is a
single line naming the offending key, for example
``deployment.yaml: physics.dragg: unknown key (allowed: drag, downwash, ground_effect)``.

============================  =================================================================
key                           meaning
============================  =================================================================
name                          free text
n_drones                      1 .. ``MAX_DRONES`` (100); defaults to len(start_positions)
start_positions               list of [x, y] [m]; default ``default_start_positions(n_drones)``
altitude                      flight (and start) altitude [m]
goal, goal_tolerance          [x, y] [m]; radius [m] within which a drone counts as arrived,
                              or ``auto``: :func:`packing_tolerance` of n_drones (0.75 m up to
                              5 drones, 0.75 sqrt(N / 5) beyond), rescaled with ``--drones N``
obstacles                     list of {shape: sphere | cylinder, centre: [x, y] or [x, y, z],
                              radius, height (cylinders only)} [m]; a sphere without z sits at
                              the flight altitude, a cylinder without z stands on the ground
arena                         {x: [min, max], y: [min, max], z: [min, max]} [m]
physics_hz, pid_hz, ctrl_hz   integer rates [Hz]; pid_hz divides physics_hz, ctrl_hz pid_hz
clock, lockstep_timeout_s     'lockstep' | 'realtime'; wall-clock wait for inputs [s]
seed, duration_s              integer >= 0; episode length [s] (a mission's cap)
start_on_ground               true: the drones stand on the ground, rotors off, until told to
                              take off (swarm_sim.core.command); false (default): they start
                              hovering at the flight altitude
physics                       {drag, ground_effect, downwash}: booleans, all false by default
============================  =================================================================

``MAX_DRONES`` (100) bounds the swarm: the default layout, the benchmarks and the O(N^2)
pairwise terms (downwash, metrics) are sized for it.
"""

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
import difflib
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from swarm_sim.core.cf2x import CF2X


MAX_DRONES = 100
CLOCK_MODES = ('lockstep', 'realtime')
OBSTACLE_SHAPES = ('sphere', 'cylinder')
START_MARGIN = 0.05  # [m] clearance on top of two collision radii between start positions

_DRONE_RADIUS = CF2X().collision_radius
_DRONE_HALF_LENGTH = 0.5 * CF2X().collision_length
# Thesis layout (docs/design.md): x = -1, these y first; then the rest of the 0.5 m column.
_FIRST_COLUMN_Y = (1.5, 1.0, 0.5, 0.0, -0.5, 2.0, -2.5, 3.0, 2.5, -1.0, -1.5, -2.0)
_COLUMN_X0 = -1.0
_COLUMN_PITCH = 0.5


def default_start_positions(n: int) -> tuple[tuple[float, float], ...]:
    """Start positions [m] of ``n`` drones in the thesis layout.

    Drones 0..7 stand at x = -1 with y = 1.5, 1, 0.5, 0, -0.5, 2, -2.5, 3 (docs/design.md); drones
    8..11 fill the rest of that 0.5 m column (y = 2.5, -1, -1.5, -2).  Further drones go to
    columns 0.5 m behind (x = -1.5, -2, ...), each filled in the same y order, 12 per column.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f'n_drones: must be an integer, got {n!r}')
    if not 1 <= n <= MAX_DRONES:
        raise ValueError(f'n_drones: must be between 1 and {MAX_DRONES}, got {n}')
    per_column = len(_FIRST_COLUMN_Y)
    return tuple(
        (_COLUMN_X0 - _COLUMN_PITCH * (i // per_column), _FIRST_COLUMN_Y[i % per_column])
        for i in range(int(n)))


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle; cylinders are vertical, ``centre`` is the middle of the solid [m]."""

    shape: str
    centre: tuple[float, float, float]
    radius: float
    height: float | None = None

    def contains(self, point, margin: float = 0.0) -> bool:
        """Whether ``point`` (3,) [m] lies within ``margin`` [m] of the solid."""
        d = np.asarray(point, dtype=float) - np.asarray(self.centre)
        if self.shape == 'sphere':
            return bool(np.linalg.norm(d) < self.radius + margin)
        return bool(math.hypot(d[0], d[1]) < self.radius + margin
                    and abs(d[2]) < 0.5 * self.height + margin)

    def to_dict(self) -> dict[str, Any]:
        """Return the YAML form of the obstacle."""
        out = {'shape': self.shape, 'centre': list(self.centre), 'radius': self.radius}
        if self.height is not None:
            out['height'] = self.height
        return out


@dataclass(frozen=True)
class PhysicsOptions:
    """Optional aerodynamic effects of the physics core (all off by default)."""

    drag: bool = False
    ground_effect: bool = False
    downwash: bool = False

    @property
    def any(self) -> bool:
        """Whether any effect needing the state at every physics step is on."""
        return self.drag or self.ground_effect or self.downwash


def packing_tolerance(n_drones: int) -> float:
    """Return the arrival radius [m] that N drones can fill: 0.75 m up to 5, then 0.75 sqrt(N/5).

    The thesis's 0.75 m holds five drones; beyond, the radius keeps their area per drone
    (0.353 m^2), so that a swarm that gathers can count as arrived.
    """
    return 0.75 * math.sqrt(max(int(n_drones), 5) / 5.0)


_DEFAULT_ARENA = ((-6.0, 6.0), (-6.0, 6.0), (0.0, 3.0))


@dataclass(frozen=True)
class Scenario:
    """One episode's set-up; validated on construction (``ValueError`` with one line)."""

    name: str = 'unnamed'
    n_drones: int = 5
    start_positions: tuple[tuple[float, float], ...] = ()  # (N, 2) [m]; () -> default layout
    altitude: float = 0.5  # [m]
    goal: tuple[float, float] = (3.0, 3.0)  # [m]
    goal_tolerance: float = 0.75  # [m]; with goal_tolerance_auto, packing_tolerance(n_drones)
    obstacles: tuple[Obstacle, ...] = ()
    arena: tuple[tuple[float, float], ...] = _DEFAULT_ARENA  # ((x0, x1), (y0, y1), (z0, z1)) [m]
    physics_hz: int = 240
    pid_hz: int = 40
    ctrl_hz: int = 5
    clock: str = 'lockstep'
    lockstep_timeout_s: float = 5.0  # [s] wall clock
    seed: int = 0
    duration_s: float = 12.0  # [s] sim time
    physics: PhysicsOptions = field(default_factory=PhysicsOptions)
    #: ``goal_tolerance: auto`` in YAML: the tolerance follows the drone count (replace, too)
    goal_tolerance_auto: bool = False
    start_on_ground: bool = False  # wait on the ground, rotors off, for a take-off command

    max_drones = MAX_DRONES

    def __post_init__(self):
        if not self.start_positions:
            object.__setattr__(self, 'start_positions', default_start_positions(self.n_drones))
        if self.goal_tolerance_auto and isinstance(self.n_drones, (int, np.integer)):
            object.__setattr__(self, 'goal_tolerance', packing_tolerance(self.n_drones))
        _validate(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], name: str | None = None) -> 'Scenario':
        """Build from the YAML mapping; unknown keys at any level raise ``ValueError``."""
        return _parse(data, name)

    def to_dict(self) -> dict[str, Any]:
        """Return the YAML mapping of this scenario (``from_dict(to_dict())`` round-trips)."""
        return {
            'name': self.name, 'n_drones': self.n_drones,
            'start_positions': [list(p) for p in self.start_positions],
            'altitude': self.altitude, 'goal': list(self.goal),
            'goal_tolerance': 'auto' if self.goal_tolerance_auto else self.goal_tolerance,
            'obstacles': [o.to_dict() for o in self.obstacles],
            'arena': {k: list(v) for k, v in zip('xyz', self.arena, strict=True)},
            'physics_hz': self.physics_hz, 'pid_hz': self.pid_hz, 'ctrl_hz': self.ctrl_hz,
            'clock': self.clock, 'lockstep_timeout_s': self.lockstep_timeout_s,
            'seed': self.seed, 'duration_s': self.duration_s,
            'start_on_ground': self.start_on_ground,
            'physics': {f.name: getattr(self.physics, f.name) for f in fields(PhysicsOptions)},
        }

    def replace(self, **changes) -> 'Scenario':
        """Return a validated copy with fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)

    @property
    def start_positions_3d(self) -> np.ndarray:
        """(N, 3) start positions [m]: at the flight altitude, or resting on the ground."""
        xy = np.asarray(self.start_positions, dtype=float).reshape(-1, 2)
        z = _DRONE_HALF_LENGTH if self.start_on_ground else self.altitude
        return np.column_stack([xy, np.full(len(xy), z)])

    @property
    def physics_steps_per_pid(self) -> int:
        """Physics steps per PID step (6 at 240 / 40 Hz)."""
        return self.physics_hz // self.pid_hz

    @property
    def pid_steps_per_ctrl(self) -> int:
        """PID steps per controller step (8 at 40 / 5 Hz)."""
        return self.pid_hz // self.ctrl_hz

    @property
    def n_ctrl_steps(self) -> int:
        """Controller steps in one episode."""
        return int(round(self.duration_s * self.ctrl_hz))

    @property
    def n_physics_steps(self) -> int:
        """Physics steps in one episode."""
        return self.n_ctrl_steps * self.pid_steps_per_ctrl * self.physics_steps_per_pid


def load_scenario(path, overrides: Mapping[str, Any] | None = None, **kw) -> Scenario:
    """Load and validate a scenario YAML file.

    ``overrides`` (and keyword arguments, which win) replace keys of the file before
    validation; nested keys are dotted, e.g. ``{'physics.drag': True}``.  Overriding
    ``n_drones`` without ``start_positions`` drops the file's start list if its length differs
    and uses ``default_start_positions(n_drones)``, so ``--drones N`` works on any scenario.
    Errors are ``ValueError('<path>: <key>: <problem>')``, one line, with ``path`` as given.
    """
    path = Path(path)
    changes = {**(overrides or {}), **kw}
    try:
        with path.open(encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except OSError as exc:
        raise ValueError(f'{path}: cannot read scenario: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(exc, 'problem', None) or ' '.join(str(exc).split())
        raise ValueError(f'{path}: not valid YAML: {problem}{where}') from None
    try:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ValueError('top level: must be a mapping of keys')
        data = _apply_overrides(dict(data), changes)
        return _parse(data, path.stem)
    except ValueError as exc:
        raise ValueError(f'{path}: {exc}') from None


def _apply_overrides(data: dict[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    for key, value in changes.items():
        *parents, leaf = str(key).split('.')
        node = data
        for i, part in enumerate(parents):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, Mapping):
                raise ValueError(f"{'.'.join(parents[:i + 1])}: cannot override inside a "
                                 f'{type(child).__name__}')
            else:
                child = node[part] = dict(child)
            node = child
        node[leaf] = value
    if ('n_drones' in changes and 'start_positions' not in changes
            and isinstance(data.get('start_positions'), list)
            and len(data['start_positions']) != data['n_drones']):
        del data['start_positions']
    return data


_TOP_KEYS = tuple(f.name for f in fields(Scenario) if f.name != 'goal_tolerance_auto')
_OBSTACLE_KEYS = ('shape', 'centre', 'radius', 'height')
_ARENA_KEYS = ('x', 'y', 'z')
_PHYSICS_KEYS = tuple(f.name for f in fields(PhysicsOptions))


def _check_keys(data: Any, allowed: tuple[str, ...], where: str) -> None:
    if not isinstance(data, Mapping):
        raise ValueError(f'{where or "top level"}: must be a mapping, got {_show(data)}')
    for key in data:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"did you mean '{close[0]}'? " if close else ''
            full = f'{where}.{key}' if where else str(key)
            raise ValueError(f'{full}: unknown key ({hint}allowed: {", ".join(sorted(allowed))})')


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f'{key}: must be a number, got {_show(value)}')
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{key}: must be finite, got {value}')
    return value


def _integer(value: Any, key: str) -> int:
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f'{key}: must be an integer, got {_show(value)}')
    return int(value)


def _boolean(value: Any, key: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f'{key}: must be true or false, got {_show(value)}')
    return bool(value)


def _vector(value: Any, key: str, sizes: tuple[int, ...]) -> tuple[float, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, '__len__'):
        raise ValueError(f'{key}: must be a list of {" or ".join(map(str, sizes))} numbers, '
                         f'got {_show(value)}')
    if len(value) not in sizes:
        raise ValueError(f'{key}: must have {" or ".join(map(str, sizes))} numbers, '
                         f'got {len(value)}')
    return tuple(_number(v, f'{key}[{i}]') for i, v in enumerate(value))


def _parse(data: Mapping[str, Any], name: str | None) -> Scenario:
    _check_keys(data, _TOP_KEYS, '')
    kw: dict[str, Any] = {}
    if 'name' in data or name is not None:
        kw['name'] = str(data.get('name', name))
    if data.get('goal_tolerance') == 'auto':
        data = {k: v for k, v in data.items() if k != 'goal_tolerance'}
        kw['goal_tolerance_auto'] = True
    elif isinstance(data.get('goal_tolerance'), str):
        raise ValueError(f"goal_tolerance: must be a radius [m] or auto, got "
                         f"{_show(data['goal_tolerance'])}")
    for key in ('altitude', 'goal_tolerance', 'lockstep_timeout_s', 'duration_s'):
        if key in data:
            kw[key] = _number(data[key], key)
    for key in ('n_drones', 'physics_hz', 'pid_hz', 'ctrl_hz', 'seed'):
        if key in data:
            kw[key] = _integer(data[key], key)
    if 'clock' in data:
        kw['clock'] = data['clock']
    if 'start_on_ground' in data:
        kw['start_on_ground'] = _boolean(data['start_on_ground'], 'start_on_ground')
    if 'goal' in data:
        kw['goal'] = _vector(data['goal'], 'goal', (2,))
    if data.get('start_positions') is not None:
        starts = data['start_positions']
        if isinstance(starts, (str, Mapping)) or not isinstance(starts, (list, tuple)):
            raise ValueError(f'start_positions: must be a list of [x, y], got {_show(starts)}')
        kw['start_positions'] = tuple(
            _vector(p, f'start_positions[{i}]', (2,)) for i, p in enumerate(starts))
        if not kw['start_positions']:
            raise ValueError('n_drones: must be between 1 and '
                             f'{MAX_DRONES}, got 0 (start_positions is empty)')
        kw.setdefault('n_drones', len(kw['start_positions']))
    altitude = kw.get('altitude', Scenario.altitude)
    if data.get('obstacles') is not None:
        items = data['obstacles']
        if not isinstance(items, (list, tuple)):
            raise ValueError(f'obstacles: must be a list, got {_show(items)}')
        kw['obstacles'] = tuple(
            _parse_obstacle(o, f'obstacles[{i}]', altitude) for i, o in enumerate(items))
    if data.get('arena') is not None:
        arena = data['arena']
        _check_keys(arena, _ARENA_KEYS, 'arena')
        kw['arena'] = tuple(
            _vector(arena[k], f'arena.{k}', (2,)) if k in arena else _DEFAULT_ARENA[i]
            for i, k in enumerate(_ARENA_KEYS))
    if data.get('physics') is not None:
        physics = data['physics']
        _check_keys(physics, _PHYSICS_KEYS, 'physics')
        kw['physics'] = PhysicsOptions(
            **{k: _boolean(v, f'physics.{k}') for k, v in physics.items()})
    return Scenario(**kw)


def _parse_obstacle(item: Any, where: str, altitude: float) -> Obstacle:
    _check_keys(item, _OBSTACLE_KEYS, where)
    for key in ('shape', 'centre', 'radius'):
        if key not in item:
            raise ValueError(f'{where}.{key}: missing')
    shape = item['shape']
    if shape not in OBSTACLE_SHAPES:
        raise ValueError(f'{where}.shape: must be one of {", ".join(OBSTACLE_SHAPES)}, '
                         f'got {_show(shape)}')
    radius = _number(item['radius'], f'{where}.radius')
    height = None
    if shape == 'cylinder':
        if 'height' not in item:
            raise ValueError(f'{where}.height: missing (cylinders need a height)')
        height = _number(item['height'], f'{where}.height')
    elif 'height' in item:
        raise ValueError(f'{where}.height: only cylinders have a height')
    centre = _vector(item['centre'], f'{where}.centre', (2, 3))
    if len(centre) == 2:
        z = altitude if shape == 'sphere' else 0.5 * (height if height is not None else 0.0)
        centre = (*centre, z)
    return Obstacle(shape=shape, centre=centre, radius=radius, height=height)


def _validate(s: Scenario) -> None:
    n = s.n_drones
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f'n_drones: must be an integer, got {_show(n)}')
    if not 1 <= n <= MAX_DRONES:
        raise ValueError(f'n_drones: must be between 1 and {MAX_DRONES}, got {n}')
    if len(s.start_positions) != n:
        raise ValueError(f'start_positions: {len(s.start_positions)} positions for '
                         f'n_drones {n}')
    for key in ('physics_hz', 'pid_hz', 'ctrl_hz'):
        rate = getattr(s, key)
        if isinstance(rate, bool) or not isinstance(rate, (int, np.integer)) or rate <= 0:
            raise ValueError(f'{key}: must be a positive integer [Hz], got {_show(rate)}')
    if s.physics_hz % s.pid_hz:
        raise ValueError(f'pid_hz: {s.pid_hz} Hz does not divide physics_hz {s.physics_hz} Hz '
                         '(physics steps per PID step must be a whole number)')
    if s.pid_hz % s.ctrl_hz:
        raise ValueError(f'ctrl_hz: {s.ctrl_hz} Hz does not divide pid_hz {s.pid_hz} Hz '
                         '(PID steps per controller step must be a whole number)')
    for key in ('pid_hz', 'ctrl_hz'):
        if 1_000_000_000 % getattr(s, key):
            raise ValueError(f'{key}: {getattr(s, key)} Hz has no whole-nanosecond period '
                             '(stamps are integer nanoseconds): use a rate that divides 1e9, '
                             'e.g. 40, 50, 100, 200, 250')
    if s.clock not in CLOCK_MODES:
        raise ValueError(f'clock: must be one of {", ".join(CLOCK_MODES)}, got {_show(s.clock)}')
    if not isinstance(s.start_on_ground, bool):
        raise ValueError(f'start_on_ground: must be true or false, got {_show(s.start_on_ground)}')
    if not isinstance(s.goal_tolerance_auto, bool):
        raise ValueError(f'goal_tolerance_auto: must be true or false, got '
                         f'{_show(s.goal_tolerance_auto)}')
    for key in ('lockstep_timeout_s', 'duration_s', 'goal_tolerance'):
        if not getattr(s, key) > 0:
            raise ValueError(f'{key}: must be > 0, got {getattr(s, key)}')
    if isinstance(s.seed, bool) or not isinstance(s.seed, (int, np.integer)) or s.seed < 0:
        raise ValueError(f'seed: must be an integer >= 0, got {_show(s.seed)}')
    if len(s.arena) != 3 or any(len(b) != 2 or not b[0] < b[1] for b in s.arena):
        raise ValueError(f'arena: need x, y, z as [min, max] with min < max, got {s.arena}')
    (x0, x1), (y0, y1), (z0, z1) = s.arena
    if not s.altitude - _DRONE_HALF_LENGTH > max(z0, 0.0) or not s.altitude < z1:
        raise ValueError(f'altitude: {s.altitude} m must lie above the ground (> '
                         f'{max(z0, 0.0) + _DRONE_HALF_LENGTH} m) and below arena.z max {z1} m')
    if not (x0 <= s.goal[0] <= x1 and y0 <= s.goal[1] <= y1):
        raise ValueError(f'goal: {list(s.goal)} lies outside the arena')
    if not isinstance(s.physics, PhysicsOptions):
        raise ValueError(f'physics: must be PhysicsOptions, got {_show(s.physics)}')
    for i, o in enumerate(s.obstacles):
        where = f'obstacles[{i}]'
        if o.shape not in OBSTACLE_SHAPES:
            raise ValueError(f'{where}.shape: must be one of {", ".join(OBSTACLE_SHAPES)}')
        if not o.radius > 0:
            raise ValueError(f'{where}.radius: must be > 0, got {o.radius}')
        if o.shape == 'cylinder' and (o.height is None or not o.height > 0):
            raise ValueError(f'{where}.height: must be > 0, got {o.height}')
        if len(o.centre) != 3:
            raise ValueError(f'{where}.centre: must have 3 numbers once resolved')
    xy = np.asarray(s.start_positions, dtype=float)
    for i, (x, y) in enumerate(xy):
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise ValueError(f'start_positions[{i}]: [{x:g}, {y:g}] lies outside the arena '
                             f'x [{x0:g}, {x1:g}], y [{y0:g}, {y1:g}]')
    min_gap = 2.0 * _DRONE_RADIUS + START_MARGIN
    if n > 1:
        d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
        d[np.tril_indices(n)] = np.inf
        i, j = np.unravel_index(np.argmin(d), d.shape)
        if d[i, j] < min_gap:
            raise ValueError(f'start_positions: drones {i} and {j} start {d[i, j]:.3f} m apart, '
                             f'closer than {min_gap:.2f} m (2 x collision radius '
                             f'{_DRONE_RADIUS} m + {START_MARGIN} m margin)')
    for i, (x, y) in enumerate(xy):
        for k, o in enumerate(s.obstacles):
            if o.contains((x, y, s.altitude), margin=_DRONE_RADIUS):
                raise ValueError(f'start_positions[{i}]: [{x:g}, {y:g}] at altitude '
                                 f'{s.altitude:g} m touches obstacles[{k}] ({o.shape} at '
                                 f'{list(o.centre)}, radius {o.radius:g} m)')
