"""What the swarm is told while it flies: take-off, landing, goals and obstacles (no ROS).

:class:`Commander` owns the world the drones fly in (the goal, its tolerance, the obstacles) and
each drone's :class:`FlightPlans` row (on the ground, taking off, flying, landing, landed). The
simulator node applies the ROS commands (``/all/takeoff``, ``/swarm/fly_to``, ``/swarm/goal``,
``/swarm/add_obstacle``, ...) through it, the in-process runner a mission's legs
(:mod:`swarm_sim.core.mission`); both at a PID step's boundary, so that a lockstep run with the
same commands at the same sim times repeats bit for bit.

A command that cannot be carried out raises :class:`CommandError` with the reason, and changes
nothing: the swarm keeps flying its last command.

Vertical motion is a plan, not a stream of setpoints: a take-off or a landing is a linear ramp
of the altitude setpoint from ``(t0, z0)`` to ``(t1, z1)``, which every PID evaluates at its own
state's sim time (``swarm_msgs/World`` carries the plans). Take-off and landing ramps start on
the next controller tick after the command (:func:`next_tick`), a period in which the new world
reaches every PID; during them the drone holds its horizontal position, and a landed drone's
rotors stop at ``t1``.
"""

from dataclasses import dataclass, replace
import math

import numpy as np

from swarm_sim.core.cf2x import DEFAULT_CF2X
from swarm_sim.core.scenario import Obstacle
from swarm_sim.core.world import SHAPES, world_arrays


#: Phases of a drone's flight; equal to ``swarm_msgs/World.PHASE_*``.
GROUND, TAKEOFF, FLYING, LANDING, LANDED = range(5)
PHASE_NAMES = ('ground', 'takeoff', 'flying', 'landing', 'landed')
#: [m] centre height of a Crazyflie resting on the ground (half its collision cylinder).
GROUND_Z = 0.5 * DEFAULT_CF2X.collision_length
#: [m] least clearance between a new obstacle and any drone (its collision radius + margin).
OBSTACLE_CLEARANCE = DEFAULT_CF2X.collision_radius + 0.1


class CommandError(ValueError):
    """A command that cannot be carried out; the message says why."""


def next_tick(t_s, ctrl_hz):
    """Return the first controller tick strictly after ``t_s`` [s] (whole nanoseconds)."""
    tick_ns = 1_000_000_000 // int(ctrl_hz)
    return (int(round(t_s * 1e9)) // tick_ns + 1) * tick_ns / 1e9


@dataclass
class FlightPlans:
    """Each drone's vertical plan: a ramp of ``kind`` from (t0, z0) to (t1, z1).

    ``kind`` (N,) is GROUND (waiting with its rotors off), TAKEOFF (flying once ``t >= t1``)
    or LANDING (landed, rotors off, once ``t >= t1``); the others are (N,) floats [s, m].
    """

    kind: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    z0: np.ndarray
    z1: np.ndarray

    @classmethod
    def flying(cls, n, altitude):
        """Plans of ``n`` drones already flying at ``altitude`` (the classic episode)."""
        return cls(np.full(n, TAKEOFF, np.uint8), np.zeros(n), np.zeros(n),
                   np.full(n, float(altitude)), np.full(n, float(altitude)))

    @classmethod
    def on_ground(cls, n):
        """Plans of ``n`` drones waiting on the ground, rotors off."""
        return cls(np.full(n, GROUND, np.uint8), np.zeros(n), np.zeros(n),
                   np.full(n, GROUND_Z), np.full(n, GROUND_Z))

    def copy(self):
        """Return an independent copy."""
        return FlightPlans(*(a.copy() for a in (self.kind, self.t0, self.t1, self.z0, self.z1)))

    def drone(self, i):
        """Return drone ``i``'s plan alone (:class:`DronePlan`, what its PID node evaluates)."""
        return DronePlan(int(self.kind[i]), *(float(a[i]) for a in (self.t0, self.t1, self.z0,
                                                                     self.z1)))

    def phase(self, t_s):
        """Return each drone's phase (N,) at ``t_s``: one of GROUND .. LANDED.

        Before its ramp starts (``t_s < t0``) a drone is in the phase it was in when the plan
        was made (on the ground before a take-off, flying before a landing): a PID that sees the
        new plan a step early or late does the same.
        """
        started, done = t_s >= self.t0, t_s >= self.t1
        takeoff = np.where(done, FLYING, np.where(started, TAKEOFF, GROUND))
        landing = np.where(done, LANDED, np.where(started, LANDING, FLYING))
        return np.where(self.kind == GROUND, GROUND,
                        np.where(self.kind == TAKEOFF, takeoff, landing)).astype(np.uint8)

    def altitude(self, t_s):
        """Return each drone's altitude setpoint (N,) [m] at ``t_s``."""
        span = np.maximum(self.t1 - self.t0, 1e-9)
        s = np.clip((t_s - self.t0) / span, 0.0, 1.0)
        return self.z0 + s * (self.z1 - self.z0)

    def motors_on(self, t_s):
        """Whether each drone's rotors turn (N,) at ``t_s`` (off on the ground and landed)."""
        phase = self.phase(t_s)
        return (phase != GROUND) & (phase != LANDED)

    def steers(self, t_s):
        """Whether each drone follows its controller's horizontal setpoint (N,): flying only."""
        return self.phase(t_s) == FLYING


@dataclass(frozen=True)
class DronePlan:
    """One drone's row of :class:`FlightPlans`, in Python numbers.

    The same answers as the row's, to the bit (the same float operations), at the cost of a
    few comparisons: a PID node evaluates its plan on every PID step.
    """

    kind: int
    t0: float
    t1: float
    z0: float
    z1: float

    def phase(self, t_s):
        """Return the drone's phase at ``t_s`` (:meth:`FlightPlans.phase`)."""
        if self.kind == GROUND:
            return GROUND
        if self.kind == TAKEOFF:
            return FLYING if t_s >= self.t1 else TAKEOFF if t_s >= self.t0 else GROUND
        return LANDED if t_s >= self.t1 else LANDING if t_s >= self.t0 else FLYING

    def altitude(self, t_s):
        """Return the altitude setpoint [m] at ``t_s`` (:meth:`FlightPlans.altitude`)."""
        s = min(max((t_s - self.t0) / max(self.t1 - self.t0, 1e-9), 0.0), 1.0)
        return self.z0 + s * (self.z1 - self.z0)

    def motors_on(self, t_s):
        """Whether the rotors turn at ``t_s`` (:meth:`FlightPlans.motors_on`)."""
        return self.phase(t_s) not in (GROUND, LANDED)

    def steers(self, t_s):
        """Whether the drone follows its horizontal setpoint at ``t_s`` (flying)."""
        return self.phase(t_s) == FLYING


def counts_as_contact(plans, t_s, kind, drone):
    """Whether a contact of ``kind`` for ``drone`` at ``t_s`` is a collision.

    A ground contact of a drone on the ground, taking off or landing is none.
    """
    return kind != 'drone_ground' or int(plans.phase(t_s)[drone]) == FLYING


class Commander:
    """The world and the flight plans of one episode, and the commands that change them.

    Args:
        scenario: the episode's :class:`~swarm_sim.core.scenario.Scenario` (its world and
            ``start_on_ground``).

    ``world`` is the current :class:`~swarm_sim.core.arrays.WorldArrays` (with ``version`` and
    ``plans``, what ``/swarm/world`` carries), ``obstacles`` its
    :class:`~swarm_sim.core.scenario.Obstacle` list (what the physics builds), ``plans`` the
    :class:`FlightPlans`; ``version`` counts the changes (0: the scenario's).
    """

    def __init__(self, scenario):
        self.scenario = scenario
        self.obstacles = list(scenario.obstacles)
        n = scenario.n_drones
        self.plans = FlightPlans.on_ground(n) if scenario.start_on_ground else \
            FlightPlans.flying(n, scenario.altitude)
        self.version = 0
        self.world = replace(world_arrays(scenario), plans=self.plans)

    # -- the goal and the obstacles -----------------------------------------------------------

    def go_to(self, goal, tolerance=None):
        """Make ``goal`` (x, y) [m] the swarm's goal, with ``tolerance`` [m] (None: keep)."""
        x, y = _finite(goal, 2, 'goal')
        lo, hi = self.world.arena_min, self.world.arena_max
        if not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1]):
            raise CommandError(f'goal [{x:g}, {y:g}] lies outside the arena x [{lo[0]:g}, '
                               f'{hi[0]:g}], y [{lo[1]:g}, {hi[1]:g}]')
        tol = self.world.goal_tolerance if tolerance is None or tolerance == 0 else tolerance
        if not (math.isfinite(tol) and tol > 0):
            raise CommandError(f'tolerance must be a radius > 0 [m], got {tol}')
        self._change(goal=np.array([x, y, self.world.goal[2]]), goal_tolerance=float(tol))

    def add_obstacle(self, shape, centre, radius, height, position):
        """Add an obstacle; ``position`` (N, 3) the drones now. Returns its index.

        A cylinder stands on the ground (``centre`` x, y); a sphere floats at ``centre``'s z,
        or the flight altitude if ``centre`` has two numbers. It must keep
        ``OBSTACLE_CLEARANCE`` from every drone and lie inside the arena.
        """
        if shape not in SHAPES:
            raise CommandError(f"shape must be one of {', '.join(SHAPES)}, got {shape!r}")
        centre = np.asarray(centre, dtype=float).ravel()
        if len(centre) not in (2, 3) or not np.all(np.isfinite(centre)):
            raise CommandError(f'centre must be 2 or 3 finite numbers [m], got '
                               f'{centre.tolist()}')
        if not (math.isfinite(radius) and radius > 0):
            raise CommandError(f'radius must be > 0 [m], got {radius}')
        if shape == 'cylinder':
            if not (math.isfinite(height) and height > 0):
                raise CommandError(f'a cylinder needs a height > 0 [m], got {height}')
            obstacle = Obstacle('cylinder', (centre[0], centre[1], 0.5 * height), float(radius),
                                float(height))
        else:
            z = centre[2] if len(centre) == 3 else self.scenario.altitude
            obstacle = Obstacle('sphere', (centre[0], centre[1], float(z)), float(radius))
        lo, hi = self.world.arena_min, self.world.arena_max
        if not (lo[0] <= centre[0] <= hi[0] and lo[1] <= centre[1] <= hi[1]):
            raise CommandError(f'centre [{centre[0]:g}, {centre[1]:g}] lies outside the arena')
        for i, p in enumerate(np.asarray(position, dtype=float)):
            if obstacle.contains(p, margin=OBSTACLE_CLEARANCE):
                raise CommandError(f'the obstacle would stand on drone {i} (at [{p[0]:.2f}, '
                                   f'{p[1]:.2f}, {p[2]:.2f}]): keep {OBSTACLE_CLEARANCE:g} m '
                                   'from every drone')
        self.obstacles.append(obstacle)
        self._sync_obstacles()
        return len(self.obstacles) - 1

    def remove_obstacle(self, index):
        """Remove obstacle ``index`` (its place in the world's arrays; later ones move up)."""
        if not 0 <= int(index) < len(self.obstacles):
            raise CommandError(f'no obstacle {index}: the world has {len(self.obstacles)} '
                               f'(indices 0..{len(self.obstacles) - 1})')
        del self.obstacles[int(index)]
        self._sync_obstacles()

    # -- take-off and landing -----------------------------------------------------------------

    def takeoff(self, drones, height, duration, t0):
        """Ramp ``drones`` from the ground to ``height`` [m] over ``duration`` [s] from ``t0``."""
        drones = self._drones(drones)
        zmax = self.world.arena_max[2]
        if not (math.isfinite(height) and GROUND_Z + 0.05 < height < zmax):
            raise CommandError(f'height must lie between {GROUND_Z + 0.05:.2f} m and the '
                               f'arena top {zmax:g} m, got {height}')
        duration = _duration(duration)
        phase = self.plans.phase(t0)
        up = [int(i) for i in drones if phase[i] not in (GROUND, LANDED)]
        if up:
            raise CommandError(f'drones {up} are not on the ground ({PHASE_NAMES[phase[up[0]]]}):'
                               ' take-off needs every drone asked to be landed')
        p = self.plans.copy()
        p.kind[drones], p.t0[drones], p.t1[drones] = TAKEOFF, t0, t0 + duration
        p.z0[drones], p.z1[drones] = GROUND_Z, float(height)
        self._change(plans=p)

    def land(self, drones, duration, t0):
        """Ramp ``drones`` from their altitude setpoint to the ground over ``duration`` [s]."""
        drones = self._drones(drones)
        duration = _duration(duration)
        phase = self.plans.phase(t0)
        down = [int(i) for i in drones if phase[i] in (GROUND, LANDED, LANDING)]
        if down:
            raise CommandError(f'drones {down} are {PHASE_NAMES[phase[down[0]]]}: land needs '
                               'every drone asked to be in the air')
        p = self.plans.copy()
        z = self.plans.altitude(t0)
        p.kind[drones], p.t0[drones], p.t1[drones] = LANDING, t0, t0 + duration
        p.z0[drones], p.z1[drones] = z[drones], 0.0
        self._change(plans=p)

    # -- internals ----------------------------------------------------------------------------

    def _drones(self, drones):
        n = self.scenario.n_drones
        ids = np.arange(n) if drones is None else np.atleast_1d(np.asarray(drones, dtype=int))
        if len(ids) == 0 or ids.min() < 0 or ids.max() >= n:
            raise CommandError(f'drones {ids.tolist()}: the swarm has drones 0..{n - 1}')
        return ids

    def _sync_obstacles(self):
        o = self.obstacles
        self._change(
            obstacle_centres=np.array([x.centre for x in o], float).reshape(-1, 3),
            obstacle_radii=np.array([x.radius for x in o], float),
            obstacle_heights=np.array([x.height or 0.0 for x in o], float),
            obstacle_shapes=np.array([SHAPES[x.shape] for x in o], np.uint8))

    def _change(self, plans=None, **world):
        if plans is not None:
            self.plans = plans
        self.version += 1
        self.world = replace(self.world, **world, plans=self.plans, version=self.version)


def _finite(values, size, name):
    try:
        out = [float(v) for v in np.asarray(values, dtype=float).ravel()]
    except (TypeError, ValueError):
        raise CommandError(f'{name} must be {size} numbers, got {values!r}') from None
    if len(out) != size or not all(map(math.isfinite, out)):
        raise CommandError(f'{name} must be {size} finite numbers [m], got {out}')
    return out


def _duration(duration):
    if not (math.isfinite(duration) and 0 < duration <= 600):
        raise CommandError(f'duration must be between 0 and 600 s, got {duration}')
    return float(duration)
