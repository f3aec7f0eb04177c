"""Missions: a list of legs the swarm flies one after the other (no ROS).

A mission file (``swarm_up --mission FILE``) is a YAML mapping with one key, ``mission``, a list
of legs; each leg is a mapping with one key, its kind, whose value holds its arguments::

    mission:
      - takeoff: {height: 0.5, duration: 2.0}
      - go_to: {goal: [2.0, 1.0], tolerance: 0.75, timeout: 20.0}
      - add_obstacle: {shape: cylinder, centre: [0.0, 2.0], radius: 0.3, height: 2.0}
      - go_to: {goal: [-1.0, 3.0], timeout: 20.0}
      - hold: {duration: 3.0}
      - land: {duration: 3.0}

``LEGS`` lists each kind's arguments and their defaults (None: required). :func:`load_mission`
checks the whole file before anything flies: an unknown kind or argument is one line naming it
and what is allowed.

:class:`MissionRunner` flies a mission through a :class:`~swarm_sim.core.command.Commander`:
at every PID step it is handed the true state, starts the next leg when the current one ended,
and records each leg's result (``summary.json``'s ``legs``):

- ``takeoff``: done when every drone finished its ramp (``arrived``); ``land``: when every drone
  rests on the ground with its rotors off (``landed``; ``drift_m`` is the farthest any drone
  came down from below where it was when the leg began);
- ``go_to``: ``arrived`` when every drone is within the tolerance of the goal (planar),
  ``timed_out`` after ``timeout`` s;
- ``hold``: ``done`` after ``duration`` s (the swarm keeps its goal);
- ``add_obstacle`` and ``remove_obstacle``: ``done`` at once, or ``rejected`` with the reason
  (an obstacle on a drone): the mission goes on with the world as it was.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np
import yaml

from swarm_sim.core.command import CommandError, GROUND_Z, LANDED, next_tick


#: Each leg kind's arguments and defaults (None: required).
LEGS = {
    'takeoff': {'height': None, 'duration': 2.0},
    'land': {'duration': 3.0},
    'go_to': {'goal': None, 'tolerance': 0.0, 'timeout': 30.0},
    'hold': {'duration': None},
    'add_obstacle': {'shape': 'cylinder', 'centre': None, 'radius': None, 'height': 2.0},
    'remove_obstacle': {'index': None},
}
#: [m] a landed drone's centre is at most this high (it rests at GROUND_Z).
LANDED_Z = GROUND_Z + 0.005


class MissionError(ValueError):
    """A mission file that cannot be flown; the message is one line naming the problem."""


@dataclass(frozen=True)
class Leg:
    """One leg: its ``kind`` (a key of ``LEGS``) and its arguments, defaults filled in."""

    kind: str
    args: dict = field(default_factory=dict)

    def to_dict(self):
        """Return the YAML form of the leg."""
        return {self.kind: dict(self.args)}


def parse_mission(data, where='mission'):
    """Return the legs (tuple of :class:`Leg`) of a mission's YAML mapping, checked."""
    if not isinstance(data, dict) or set(data) != {'mission'}:
        keys = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise MissionError(f'{where}: needs one top-level key, mission (a list of legs), got '
                           f'{keys}')
    items = data['mission']
    if not isinstance(items, list) or not items:
        raise MissionError(f'{where}: mission must be a non-empty list of legs')
    legs = []
    for i, item in enumerate(items):
        at = f'{where}: mission[{i}]'
        if not isinstance(item, dict) or len(item) != 1:
            raise MissionError(f'{at}: a leg is one key, its kind (one of {", ".join(LEGS)})')
        (kind, args), = item.items()
        if kind not in LEGS:
            raise MissionError(f'{at}: unknown leg {kind!r} (allowed: {", ".join(LEGS)})')
        args = {} if args is None else args
        if not isinstance(args, dict):
            raise MissionError(f'{at}.{kind}: its arguments must be a mapping, got {args!r}')
        unknown = sorted(set(args) - set(LEGS[kind]))
        if unknown:
            raise MissionError(f'{at}.{kind}: unknown key {unknown[0]!r} (allowed: '
                               f'{", ".join(LEGS[kind])})')
        full = {k: args.get(k, default) for k, default in LEGS[kind].items()}
        missing = [k for k, v in full.items() if v is None]
        if missing:
            raise MissionError(f'{at}.{kind}: missing {missing[0]!r}')
        legs.append(Leg(kind, _checked(kind, full, f'{at}.{kind}')))
    return tuple(legs)


def load_mission(path):
    """Load and check a mission file; raises MissionError (one line)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as error:
        raise MissionError(f'{path}: cannot read the mission: {error.strerror or error}') \
            from None
    except yaml.YAMLError as error:
        raise MissionError(f'{path}: not valid YAML: {" ".join(str(error).split())}') from None
    return parse_mission(data, str(path))


def _checked(kind, args, at):
    out = dict(args)
    for key in ('height', 'duration', 'timeout', 'radius'):
        if key in out:
            value = out[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or value <= 0:
                raise MissionError(f'{at}.{key}: must be a number > 0, got {value!r}')
            out[key] = float(value)
    if 'tolerance' in out:
        value = out['tolerance']
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value) or value < 0:
            raise MissionError(f"{at}.tolerance: must be a radius >= 0 [m] (0: the world's), "
                               f'got {value!r}')
        out['tolerance'] = float(value)
    for key, sizes in (('goal', (2,)), ('centre', (2, 3))):
        if key in out:
            value = out[key]
            ok = isinstance(value, (list, tuple)) and len(value) in sizes and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in value)
            if not ok:
                raise MissionError(f'{at}.{key}: must be {" or ".join(map(str, sizes))} finite '
                                   f'numbers [m], got {value!r}')
            out[key] = [float(v) for v in value]
    if 'index' in out and (isinstance(out['index'], bool) or not isinstance(out['index'], int)
                           or out['index'] < 0):
        raise MissionError(f'{at}.index: must be an obstacle index >= 0, got {out["index"]!r}')
    return out


def mission_time_limit(legs):
    """Return the longest a mission can take [s sim time]: every leg to its limit, plus 5 s."""
    total = 5.0
    for leg in legs:
        a = leg.args
        total += {'takeoff': a.get('duration', 0) + 5.0, 'land': a.get('duration', 0) + 5.0,
                  'go_to': a.get('timeout', 0), 'hold': a.get('duration', 0)}.get(leg.kind, 0)
    return total


class MissionRunner:
    """Flies ``legs`` through ``commander``, one leg after the other.

    Args:
        legs: the mission (:func:`parse_mission`).
        commander: the episode's :class:`~swarm_sim.core.command.Commander`.
        ctrl_hz: the controller rate: take-off and landing ramps start on the next tick.

    Call :meth:`update` with every PID step's true state; ``finished`` once every leg ended,
    ``results`` the legs' results so far.
    """

    def __init__(self, legs, commander, ctrl_hz):
        self.legs = tuple(legs)
        self.commander = commander
        self.ctrl_hz = int(ctrl_hz)
        self.index = -1          # the leg flying now
        self.results = []
        self._leg = None         # dict of the leg in flight
        self._contacts = 0

    @property
    def finished(self):
        """Whether every leg ended."""
        return self.index >= len(self.legs)

    def add_contacts(self, count):
        """Count ``count`` collisions in the leg flying now."""
        self._contacts += int(count)

    def update(self, t_s, position):
        """Advance the mission at the state of sim time ``t_s`` (``position`` (N, 3) [m])."""
        while not self.finished:
            if self._leg is None:
                self._start(t_s, position)
                continue
            outcome = self._outcome(t_s, position)
            if outcome is None:
                return
            self._end(t_s, position, outcome)

    def _start(self, t_s, position):
        self.index += 1
        if self.finished:
            return
        leg = self.legs[self.index]
        a, c = leg.args, self.commander
        self._leg = {'leg': self.index, 'kind': leg.kind, 'start_s': round(t_s, 6)}
        self._contacts = 0
        try:
            if leg.kind == 'takeoff':
                t0 = next_tick(t_s, self.ctrl_hz)
                c.takeoff(None, a['height'], a['duration'], t0)
                self._leg['ends_s'] = t0 + a['duration']
            elif leg.kind == 'land':
                self._leg['from'] = position[:, :2].copy()
                t0 = next_tick(t_s, self.ctrl_hz)
                c.land(None, a['duration'], t0)
                self._leg['ends_s'] = t0 + a['duration']
            elif leg.kind == 'go_to':
                self._leg['goal'] = list(a['goal'])
                c.go_to(a['goal'], a['tolerance'] or None)
            elif leg.kind == 'add_obstacle':
                self._leg.update(centre=list(a['centre'][:2]), radius=a['radius'])
                c.add_obstacle(a['shape'], a['centre'], a['radius'], a['height'], position)
            elif leg.kind == 'remove_obstacle':
                c.remove_obstacle(a['index'])
        except CommandError as error:
            self._leg['reason'] = str(error)
            self._end(t_s, position, 'rejected')

    def _outcome(self, t_s, position):
        leg, a = self.legs[self.index], self.legs[self.index].args
        elapsed = t_s - self._leg['start_s']
        if leg.kind in ('add_obstacle', 'remove_obstacle'):
            return 'done'
        if leg.kind == 'hold':
            return 'done' if elapsed >= a['duration'] - 1e-9 else None
        if leg.kind == 'takeoff':
            return 'arrived' if t_s >= self._leg['ends_s'] else None
        if leg.kind == 'land':
            plans = self.commander.plans
            down = (plans.phase(t_s) == LANDED) & (position[:, 2] <= LANDED_Z)
            if down.all():
                return 'landed'
            return 'timed_out' if t_s >= self._leg['ends_s'] + 5.0 else None
        distance = self._goal_distance(position)
        if (distance <= self.commander.world.goal_tolerance).all():
            return 'arrived'
        return 'timed_out' if elapsed >= a['timeout'] - 1e-9 else None

    def _goal_distance(self, position):
        return np.linalg.norm(position[:, :2] - self.commander.world.goal[:2], axis=1)

    def _end(self, t_s, position, outcome):
        leg = self._leg
        leg.pop('ends_s', None)
        distance = self._goal_distance(position)
        tolerance = self.commander.world.goal_tolerance
        leg.update(outcome=outcome, end_s=round(t_s, 6),
                   duration_s=round(t_s - leg['start_s'], 6), contacts=self._contacts,
                   at_goal=int((distance <= tolerance).sum()),
                   farthest_m=round(float(distance.max()), 4))
        if 'from' in leg:
            drift = np.linalg.norm(position[:, :2] - leg.pop('from'), axis=1)
            leg['drift_m'] = round(float(drift.max()), 4)
            leg['max_height_m'] = round(float(position[:, 2].max()), 4)
        self.results.append(leg)
        self._leg = None
