"""Procedural scenarios for the generalization benchmark: one seed, one scenario (no ROS).

``generate_scenario(seed)`` draws, from ``numpy.random.default_rng(seed)`` alone:

* N drones, 3 to 12, at an altitude of 0.3 to 1.2 m;
* a goal anywhere in a 4 m x 4 m box, approached from any direction (0-360 degrees) by a swarm
  whose centre starts 4 to 6 m away, in random cells of a 0.5 m grid (jittered, never closer
  than 0.3 m, the grid turned by a random angle), the formation the Boids demonstrations use;
* 0 to 3 obstacles, spheres (centred at the flight altitude) and cylinders (standing on the
  ground, taller than the flight altitude), radius 0.25 to 0.6 m, placed 20-80 % of the way
  from the swarm to the goal and up to 3 m to either side of the direct path. Obstacles keep
  1 m from every start position, 0.5 m from the goal's tolerance circle and 1.5 m from each
  other, so every scenario has a way through and room to settle at the goal (an obstacle that
  breaks this is drawn again from the same generator, and left out if it finds no place:
  of 200 held-out scenarios, 60 have no obstacle, 42 one, 50 two and 48 three).

The goal tolerance is the thesis's 0.75 m for N <= 5; beyond, ``goal_tolerance(N)`` keeps the
area per drone of five drones in 0.75 m (0.353 m^2), ``0.75 sqrt(N / 5)``: a swarm of N drones
that keeps its spacing cannot pack inside the thesis's circle (12 drones: 1.16 m).

Seed ranges (:data:`SEED_RANGES`) keep training, choices and reports apart: DAgger flies
``train`` seeds, models and settings were chosen on ``tune`` seeds, figures are reported only
on ``heldout`` seeds, and the tests fly ``test`` seeds.
"""

import math

import numpy as np

from swarm_sim.core.scenario import Obstacle, packing_tolerance, Scenario


#: First seed and size of each range of scenario seeds (see the module docstring).
SEED_RANGES = {
    'train': (1_000_000, 1_000_000),
    'tune': (2_000_000, 1_000_000),
    'heldout': (3_000_000, 1_000_000),
    'test': (4_000_000, 1_000_000),
}

MIN_DRONES, MAX_DRONES = 3, 12
ALTITUDE = (0.3, 1.2)            # [m]
GOAL_BOX = ((-2.0, 2.0), (-2.0, 2.0))   # [m] x, y
START_DISTANCE = (4.0, 6.0)      # [m] swarm centre to goal
FORMATION_SPACING = 0.5          # [m] grid pitch of the start formation
FORMATION_MIN_GAP = 0.3          # [m]
MAX_OBSTACLES = 3
OBSTACLE_RADIUS = (0.25, 0.6)    # [m]
OBSTACLE_FRACTION = (0.2, 0.8)   # [-] of the way from swarm centre to goal
OBSTACLE_OFFSET = 3.0            # [m] to either side of the direct path
CLEARANCE_START = 1.0            # [m] obstacle surface to any start position
CLEARANCE_GOAL = 0.5             # [m] obstacle surface to the goal tolerance circle
CLEARANCE_OBSTACLES = 1.5        # [m] between obstacle surfaces (3 comfort distances)
DURATION_S = 15.0                # [s]: 6 m at 1 m/s, a detour and the settling
ARENA_MARGIN = 3.0               # [m] around everything
_TRIES = 200


def goal_tolerance(n_drones: int) -> float:
    """Return the arrival radius [m] for N drones (``scenario.packing_tolerance``)."""
    return packing_tolerance(n_drones)


def seed_range(name: str, count: int, offset: int = 0) -> list:
    """Return ``count`` seeds of range ``name`` starting ``offset`` into it."""
    start, size = SEED_RANGES[name]
    if offset < 0 or count < 0 or offset + count > size:
        raise ValueError(f'{name} seeds: offset {offset} + count {count} exceed the range of '
                         f'{size}')
    return list(range(start + offset, start + offset + count))


def seed_kind(seed: int) -> str:
    """Return the name of the range ``seed`` belongs to, or ``'other'``."""
    for name, (start, size) in SEED_RANGES.items():
        if start <= seed < start + size:
            return name
    return 'other'


def _formation(rng, n):
    """Return (n, 2) offsets: random cells of a jittered, rotated grid (no two too close)."""
    grid = math.ceil(math.sqrt(2 * n))
    cells = rng.permutation(grid * grid)[:n]
    xy = np.stack([cells % grid, cells // grid], -1).astype(float)
    offsets = (xy + 0.5 - grid / 2) * FORMATION_SPACING
    jitter = 0.5 * (FORMATION_SPACING - FORMATION_MIN_GAP)
    offsets = offsets + rng.uniform(-jitter, jitter, size=(n, 2))
    angle = rng.uniform(0.0, 2 * math.pi)
    c, s = math.cos(angle), math.sin(angle)
    return offsets @ np.array([[c, s], [-s, c]])


def _draw_obstacles(rng, count, centre, goal, starts, tolerance):
    """Return up to ``count`` (xy, radius) pairs that keep the clearances.

    Obstacles are placed one after the other, each drawn again (up to ``_TRIES`` times) until it
    keeps its clearances from the starts, the goal and the obstacles placed before it; one that
    finds no place is left out.
    """
    towards = (goal - centre) / np.linalg.norm(goal - centre)
    side = np.array([-towards[1], towards[0]])
    placed = []
    for _ in range(count):
        for _ in range(_TRIES):
            radius = rng.uniform(*OBSTACLE_RADIUS)
            xy = (centre + rng.uniform(*OBSTACLE_FRACTION) * (goal - centre)
                  + rng.uniform(-OBSTACLE_OFFSET, OBSTACLE_OFFSET) * side)
            if (np.min(np.linalg.norm(starts - xy, axis=1)) >= radius + CLEARANCE_START
                    and np.linalg.norm(goal - xy) >= radius + tolerance + CLEARANCE_GOAL
                    and all(np.linalg.norm(xy - p) >= radius + r + CLEARANCE_OBSTACLES
                            for p, r in placed)):
                placed.append((xy, radius))
                break
    return placed


def generate_scenario(seed: int, n_drones=None) -> Scenario:
    """Return the procedural scenario of ``seed`` (``n_drones`` overrides the drawn N)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(MIN_DRONES, MAX_DRONES + 1))
    n = n if n_drones is None else int(n_drones)
    altitude = float(rng.uniform(*ALTITUDE))
    goal = np.array([rng.uniform(*GOAL_BOX[0]), rng.uniform(*GOAL_BOX[1])])
    heading = rng.uniform(0.0, 2 * math.pi)
    distance = rng.uniform(*START_DISTANCE)
    centre = goal - distance * np.array([math.cos(heading), math.sin(heading)])
    starts = centre + _formation(rng, n)
    tolerance = goal_tolerance(n)
    count = int(rng.integers(0, MAX_OBSTACLES + 1))
    placed = _draw_obstacles(rng, count, centre, goal, starts, tolerance)
    obstacles = []
    for xy, radius in placed:
        if rng.random() < 0.5:
            obstacles.append(Obstacle('sphere', (float(xy[0]), float(xy[1]), altitude),
                                      float(radius)))
        else:
            height = float(2.0 * altitude + rng.uniform(0.3, 1.0))
            obstacles.append(Obstacle('cylinder', (float(xy[0]), float(xy[1]), 0.5 * height),
                                      float(radius), height))
    points = np.vstack([starts, goal[None]])
    low = np.floor(points.min(0) - ARENA_MARGIN)
    high = np.ceil(points.max(0) + ARENA_MARGIN)
    top = max([altitude + 1.5] + [o.centre[2] + 0.5 * (o.height or 2 * o.radius)
                                  for o in obstacles])
    return Scenario(
        name=f'generated-{seed}', n_drones=n,
        start_positions=tuple((float(x), float(y)) for x, y in starts),
        altitude=altitude, goal=(float(goal[0]), float(goal[1])), goal_tolerance=tolerance,
        obstacles=tuple(obstacles),
        arena=((float(low[0]), float(high[0])), (float(low[1]), float(high[1])),
               (0.0, float(math.ceil(top)))),
        seed=int(seed) % (2 ** 31), duration_s=DURATION_S)


#: Generated missions (:func:`generate_mission`): drones, legs between take-off and landing.
MISSION_DRONES = (3, 8)
MISSION_LEGS = (3, 6)             # the legs between take-off and landing
MISSION_BOX = ((-3.0, 3.0), (-3.0, 3.0))   # [m] where goals lie
MISSION_HOP = 2.5                 # [m] least distance from one goal to the next
MISSION_OBSTACLE_RADIUS = (0.2, 0.4)   # [m]
MISSION_OBSTACLE_CLEARANCE = 0.3  # [m] obstacle surface to a goal's tolerance circle
MISSION_SPEED = 0.5               # [m/s] a go_to's timeout: 10 s + its distance at this speed


def generate_mission(seed: int):
    """Return ``(scenario, legs)``: the procedural mission of ``seed``, from its rng alone.

    3 to 8 drones stand on the ground in the formation of :func:`generate_scenario` around the
    arena's centre, at a flight altitude of 0.4 to 0.8 m, with no obstacle. The mission takes
    off, flies 3 to 6 legs and lands: each leg a ``go_to`` (a goal anywhere in a 6 m x 6 m box,
    at least 2.5 m from the last one, clear of the obstacles; timeout 10 s + 2 s per metre), an
    ``add_obstacle`` (a cylinder or a sphere of radius 0.2 to 0.4 m on the way from the last
    goal to the next, 40-60 % of the way and up to 0.5 m to a side, clear of every goal's
    tolerance circle by 0.3 m) or a ``hold`` of 1 to 3 s; the first leg is a go_to and an
    obstacle is always followed by one.
    """
    from swarm_sim.core.mission import parse_mission

    rng = np.random.default_rng(seed)
    n = int(rng.integers(MISSION_DRONES[0], MISSION_DRONES[1] + 1))
    altitude = float(rng.uniform(0.4, 0.8))
    tolerance = goal_tolerance(n)
    starts = _formation(rng, n)
    count = int(rng.integers(MISSION_LEGS[0], MISSION_LEGS[1] + 1))
    kinds = ['go_to']
    while len(kinds) < count:
        kinds.append(str(rng.choice(['go_to', 'add_obstacle', 'hold'], p=[0.55, 0.25, 0.2])))
    last_go_to = max(i for i, kind in enumerate(kinds) if kind == 'go_to')
    # An obstacle is always followed by a go_to that meets it.
    kinds = ['go_to' if kind == 'add_obstacle' and i > last_go_to else kind
             for i, kind in enumerate(kinds)]
    legs = [{'takeoff': {'height': round(altitude, 3), 'duration': 2.0}}]
    here, obstacles = starts.mean(axis=0), []
    goals = []
    for _ in range(kinds.count('go_to')):
        for _ in range(_TRIES):
            goal = np.array([rng.uniform(*MISSION_BOX[0]), rng.uniform(*MISSION_BOX[1])])
            if np.linalg.norm(goal - (goals[-1] if goals else here)) >= MISSION_HOP:
                break
        goals.append(goal)
    pending = iter(goals)
    for i, kind in enumerate(kinds):
        if kind == 'go_to':
            goal = next(pending)
            legs.append({'go_to': {'goal': [round(float(v), 3) for v in goal],
                                   'timeout': round(10.0 + np.linalg.norm(goal - here)
                                                    / MISSION_SPEED, 1)}})
            here = goal
        elif kind == 'hold':
            legs.append({'hold': {'duration': round(float(rng.uniform(1.0, 3.0)), 1)}})
        else:
            ahead = goals[kinds[:i].count('go_to')]
            placed = _mission_obstacle(rng, here, ahead, [here, *goals], tolerance, altitude)
            if placed is not None:
                legs.append({'add_obstacle': placed})
                obstacles.append(placed)
    legs.append({'land': {'duration': 3.0}})
    span = 3.0 + ARENA_MARGIN
    scenario = Scenario(
        name=f'mission-{seed}', n_drones=n,
        start_positions=tuple((float(x), float(y)) for x, y in starts), altitude=altitude,
        goal=(float(starts[:, 0].mean()), float(starts[:, 1].mean())),
        goal_tolerance=tolerance, start_on_ground=True,
        arena=((-span, span), (-span, span), (0.0, 3.0)), seed=int(seed) % (2 ** 31),
        duration_s=DURATION_S)
    return scenario, parse_mission({'mission': legs}, f'mission {seed}')


def _mission_obstacle(rng, here, ahead, goals, tolerance, altitude):
    """Return an add_obstacle leg's arguments on the way from ``here`` to ``ahead``, or None.

    It keeps clear of the tolerance circle of every point of ``goals``.
    """
    way = ahead - here
    side = np.array([-way[1], way[0]]) / max(np.linalg.norm(way), 1e-9)
    for _ in range(_TRIES):
        radius = float(rng.uniform(*MISSION_OBSTACLE_RADIUS))
        xy = here + rng.uniform(0.4, 0.6) * way + rng.uniform(-0.5, 0.5) * side
        clear = radius + tolerance + MISSION_OBSTACLE_CLEARANCE
        if all(np.linalg.norm(xy - g) >= clear for g in goals):
            shape = 'cylinder' if rng.random() < 0.5 else 'sphere'
            leg = {'shape': shape, 'centre': [round(float(v), 3) for v in xy],
                   'radius': round(radius, 3)}
            if shape == 'cylinder':
                leg['height'] = round(2.0 * altitude + 0.5, 3)
            else:
                leg['centre'].append(round(altitude, 3))
            return leg
    return None
