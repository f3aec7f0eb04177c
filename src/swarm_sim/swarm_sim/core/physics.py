"""PyBullet physics of a Crazyflie swarm, with arrays in and out (no ROS, no wall clock).

Each ``SwarmPhysics`` owns its own PyBullet client (``p.DIRECT`` unless ``gui=True``), so several
can live in one process.  Time is the physics step counter; ``time = step_count / physics_hz``.

Per physics step every drone gets one net force and one torque, both in its body frame
(``LINK_FRAME`` on the base link, whose frame is the centre of mass)::

    w2      = clip(rpm, 0, max_rpm)^2                       (N, 4) [rpm^2]
    (T, tau) = w2 @ A^T          A = CF2X.wrench_matrix    (N, 4) [N], [N m]
    F_body  = (0, 0, T) (+ drag, ground effect, downwash when switched on)

This is the same wrench as four rotor forces at the rotor positions plus the yaw torque, at two
PyBullet calls per drone instead of five.  Verified (see test_physics.py) for rotated bodies:
PyBullet 3.2.7 applies both ``applyExternalForce`` and ``applyExternalTorque`` with
``LINK_FRAME`` in the body frame for a multibody base (older releases swapped LINK_FRAME and
WORLD_FRAME for base torques: bullet3 issue #1949, fixed by PR #3950; the tests would catch a
regression).  With the aerodynamic options off the wrench only changes when the rpm do,
so the state is read from PyBullet only when ``state()`` is called (once per PID step);
with any option on it is read at every physics step.

Contacts: one ``getContactPoints()`` per physics step for the whole world.  A pair of bodies
counts as touching from the first step a contact point has distance <= 0 until no point of
that pair is closer than ``RELEASE_DISTANCE``; ``step`` reports each onset once, as a
``ContactEvent``.  Contacts present right after ``reset`` are not events.
"""

from dataclasses import dataclass
import math
import weakref

import numpy as np
import pybullet as p

from swarm_sim.core.cf2x import (
    CF2X,
    create_cf2x_body,
    create_cf2x_shapes,
    DEFAULT_CF2X,
    quaternion_to_matrix,
    quaternion_to_rpy,
)
from swarm_sim.core.scenario import Obstacle, PhysicsOptions, Scenario


RELEASE_DISTANCE = 0.002  # [m] gap that ends a contact (hysteresis against contact jitter)
DRONE_DRONE, DRONE_OBSTACLE, DRONE_GROUND = 'drone_drone', 'drone_obstacle', 'drone_ground'
GROUND = -1  # ``ContactEvent.b`` of a ground contact

_ZERO3 = (0.0, 0.0, 0.0)
_NO_EFFECTS = PhysicsOptions()


@dataclass(frozen=True)
class ContactEvent:
    """Onset of a contact.

    ``step`` is the step count right after the physics step in which the bodies first touched
    (its time is ``step / physics_hz``).  ``a`` is a drone index; ``b`` is the other drone's
    index (then ``a < b``), an obstacle index (position in the scenario's obstacle list), or
    ``GROUND`` (-1).
    """

    step: int
    kind: str  # 'drone_drone' | 'drone_obstacle' | 'drone_ground'
    a: int
    b: int


@dataclass(frozen=True)
class SwarmState:
    """State of all drones at ``step_count``; arrays are read-only, world frame, SI units."""

    position: np.ndarray  # (N, 3) [m]
    quaternion: np.ndarray  # (N, 4) xyzw
    rpy: np.ndarray  # (N, 3) [rad] roll, pitch, yaw
    velocity: np.ndarray  # (N, 3) [m/s]
    angular_velocity: np.ndarray  # (N, 3) [rad/s], world frame
    step_count: int
    time: float  # [s] = step_count / physics_hz


class SwarmPhysics:
    """N Crazyflies (CF2X) and static obstacles in one PyBullet world.

    ``start_positions`` (N, 3) [m]; ``obstacles`` a sequence of ``scenario.Obstacle``;
    ``physics_hz`` the fixed step rate.  Rotor speeds start at the hover rpm, so drones spawned
    in the air hover until commanded; a drone whose rpm is not updated keeps its last rpm.
    """

    def __init__(self, start_positions, obstacles=(), physics_hz: int = 240,
                 options: PhysicsOptions = _NO_EFFECTS, gui: bool = False,
                 params: CF2X = DEFAULT_CF2X, seed: int | None = None):
        start = _as_positions(start_positions)
        if not physics_hz > 0:
            raise ValueError(f'physics_hz: must be > 0, got {physics_hz}')
        self.params = params
        self.options = options
        self.physics_hz = physics_hz
        self.dt = 1.0 / physics_hz
        self.obstacles = tuple(obstacles)
        self.n_drones = len(start)
        self._client = p.connect(p.GUI if gui else p.DIRECT)
        if self._client < 0:
            raise RuntimeError('PyBullet: cannot connect' + (' a GUI (only one per process)'
                                                              if gui else ''))
        cid = self._client
        self._finalizer = weakref.finalize(self, _disconnect, cid)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=cid)
        p.setGravity(0.0, 0.0, -params.g, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.dt, numSubSteps=0, deterministicOverlappingPairs=1,
            physicsClientId=cid)
        self._ground_id = self._create_ground()
        shapes = create_cf2x_shapes(cid, params)
        self._drone_ids = [create_cf2x_body(cid, pos, params=params, shapes=shapes)
                           for pos in start]
        self._obstacle_ids = [self._create_obstacle(o) for o in self.obstacles]
        self._owner = {self._ground_id: ('ground', GROUND)}
        self._owner.update({b: ('drone', i) for i, b in enumerate(self._drone_ids)})
        self._owner.update({b: ('obstacle', i) for i, b in enumerate(self._obstacle_ids)})
        self._wrench = params.wrench_matrix.T.copy()  # (4, 4): w2 (N, 4) @ -> (T, tx, ty, tz)
        self._start = start
        self.reset(start, seed=seed)

    @classmethod
    def from_scenario(cls, scenario: Scenario, gui: bool = False,
                      params: CF2X = DEFAULT_CF2X) -> 'SwarmPhysics':
        """Build the world of a scenario: its drones, obstacles, rate and physics options."""
        return cls(scenario.start_positions_3d, scenario.obstacles, scenario.physics_hz,
                   scenario.physics, gui=gui, params=params, seed=scenario.seed)

    # -- episode ---------------------------------------------------------------------------

    def reset(self, start_positions=None, seed: int | None = None, orientations=None,
              velocities=None) -> SwarmState:
        """Put the drones back at rest (or the given pose / velocity), rpm at hover, step 0.

        ``start_positions`` (N, 3) [m] defaults to the previous start; ``orientations`` (N, 4)
        xyzw; ``velocities`` (N, 3) [m/s].  ``seed`` is recorded only: the physics is
        deterministic and draws no random numbers.
        """
        cid = self._client
        start = self._start if start_positions is None else _as_positions(start_positions)
        if len(start) != self.n_drones:
            raise ValueError(f'start_positions: {len(start)} rows for {self.n_drones} drones')
        quat = _rows(orientations, (self.n_drones, 4), 'orientations', (0.0, 0.0, 0.0, 1.0))
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        vel = _rows(velocities, (self.n_drones, 3), 'velocities', _ZERO3)
        self._start = start
        self.seed = seed
        for b, x, q, v in zip(self._drone_ids, start.tolist(), quat.tolist(), vel.tolist(),
                              strict=True):
            p.resetBasePositionAndOrientation(b, x, q, physicsClientId=cid)
            p.resetBaseVelocity(b, v, _ZERO3, physicsClientId=cid)
        self._step_count = 0
        self._cache: SwarmState | None = None
        self._rpm = np.full((self.n_drones, 4), self.params.hover_rpm)
        self._wrench_lists = None
        p.performCollisionDetection(physicsClientId=cid)
        self._active: dict[tuple[str, int, int], int] = {}
        self._detect_contacts([], record=False)
        return self.state()

    @property
    def step_count(self) -> int:
        """Physics steps since ``reset``."""
        return self._step_count

    @property
    def time(self) -> float:
        """Simulated time since ``reset`` [s]."""
        return self._step_count / self.physics_hz

    @property
    def rpm(self) -> np.ndarray:
        """(N, 4) rotor speeds currently applied [rpm] (a copy)."""
        return self._rpm.copy()

    @property
    def client_id(self) -> int:
        """PyBullet physics client id of this world."""
        return self._client

    def active_contacts(self) -> tuple[ContactEvent, ...]:
        """Contacts ongoing now, each with the step of its onset."""
        return tuple(ContactEvent(step, kind, a, b)
                     for (kind, a, b), step in sorted(self._active.items()))

    # -- hot path --------------------------------------------------------------------------

    def set_rpm(self, rpm, drones=None) -> None:
        """Set rotor speeds [rpm]: (N, 4), or (len(drones), 4) for the drones selected.

        ``drones`` is an index array or a boolean mask (N,).  Values are clipped to
        [0, max_rpm]; non-finite values raise ``ValueError``.
        """
        rpm = np.asarray(rpm, dtype=float)
        if drones is None:
            if rpm.shape != (self.n_drones, 4):
                raise ValueError(f'rpm: expected shape ({self.n_drones}, 4), got {rpm.shape}')
            target = slice(None)
        else:
            target = np.asarray(drones)
            count = int(target.sum()) if target.dtype == bool else target.size
            rpm = rpm.reshape(count, 4) if rpm.size == count * 4 else rpm
            if rpm.shape != (count, 4):
                raise ValueError(f'rpm: expected shape ({count}, 4), got {rpm.shape}')
        if not np.all(np.isfinite(rpm)):
            raise ValueError('rpm: contains NaN or inf')
        self._rpm[target] = np.clip(rpm, 0.0, self.params.max_rpm)
        self._wrench_lists = None

    def step(self, rpm=None, n_steps: int = 1) -> list[ContactEvent]:
        """Advance ``n_steps`` physics steps; ``rpm`` (N, 4) replaces the rotor speeds first.

        Returns the contact onsets of these steps, in order.
        """
        if rpm is not None:
            self.set_rpm(rpm)
        events: list[ContactEvent] = []
        cid = self._client
        apply_force, apply_torque = p.applyExternalForce, p.applyExternalTorque
        step_simulation, link_frame = p.stepSimulation, p.LINK_FRAME
        aero = self.options.any
        for _ in range(n_steps):
            if aero:
                forces, torques = self._aero_wrench()
            else:
                if self._wrench_lists is None:
                    self._wrench_lists = self._rotor_wrench(self._rpm ** 2)
                forces, torques = self._wrench_lists
            for body, force, torque in zip(self._drone_ids, forces, torques, strict=True):
                apply_force(body, -1, force, _ZERO3, link_frame, cid)
                apply_torque(body, -1, torque, link_frame, cid)
            step_simulation(cid)
            self._step_count += 1
            self._cache = None
            self._detect_contacts(events)
        return events

    def state(self) -> SwarmState:
        """Read the state of every drone (cached until the next step)."""
        if self._cache is not None:
            return self._cache
        cid, get_pose, get_twist = self._client, p.getBasePositionAndOrientation, p.getBaseVelocity
        rows = []
        for body in self._drone_ids:
            x, q = get_pose(body, cid)
            v, w = get_twist(body, cid)
            rows.append(x + q + v + w)
        flat = np.array(rows)  # (N, 13): position, quaternion, velocity, angular velocity
        position, quaternion = flat[:, 0:3], flat[:, 3:7]
        velocity, angular = flat[:, 7:10], flat[:, 10:13]
        rpy = quaternion_to_rpy(quaternion)
        for a in (position, quaternion, velocity, angular, rpy):
            a.setflags(write=False)
        self._cache = SwarmState(position, quaternion, rpy, velocity, angular,
                                 self._step_count, self._step_count / self.physics_hz)
        return self._cache

    def _rotor_wrench(self, w2: np.ndarray, extra_wrench=None, extra_force=None):
        """Body-frame force and torque lists (N, 3) from squared rotor speeds (N, 4)."""
        wrench = w2 @ self._wrench  # (N, 4): T [N], tau_x, tau_y, tau_z [N m]
        if extra_wrench is not None:
            wrench += extra_wrench
        force = np.zeros((self.n_drones, 3))
        force[:, 2] = wrench[:, 0]
        if extra_force is not None:
            force += extra_force
        return force.tolist(), wrench[:, 1:].tolist()

    def _aero_wrench(self):
        """Rotor wrench plus the switched-on effects, from the state of this step."""
        prm, opt = self.params, self.options
        s = self.state()
        rot = quaternion_to_matrix(s.quaternion)  # (N, 3, 3) body to world
        w2 = self._rpm ** 2
        extra_wrench = None
        extra_force = np.zeros((self.n_drones, 3))  # body frame [N]
        if opt.ground_effect:
            # Extra thrust per rotor, kf w^2 c (r_prop / (4 h))^2 (no extra yaw torque).
            xy = np.asarray(prm.rotor_xy)  # (4, 2)
            heights = s.position[:, 2:3] + rot[:, 2, 0:1] * xy[:, 0] + rot[:, 2, 1:2] * xy[:, 1]
            heights = np.maximum(heights, prm.ground_effect_clip)  # (N, 4) rotor heights [m]
            gain = prm.ground_effect_coeff * (prm.prop_radius / (4.0 * heights)) ** 2
            upright = (np.abs(s.rpy[:, 0]) < math.pi / 2) & (np.abs(s.rpy[:, 1]) < math.pi / 2)
            extra_wrench = (w2 * gain * upright[:, None]) @ self._wrench
            extra_wrench[:, 3] = 0.0
        if opt.drag:
            spin = np.sum(2.0 * math.pi / 60.0 * self._rpm, axis=1)  # (N,) [rad/s]
            v_body = np.einsum('nji,nj->ni', rot, s.velocity)
            extra_force -= np.asarray(prm.drag_coeff) * v_body * spin[:, None]
        if opt.downwash and self.n_drones > 1:
            extra_force += _downwash(s.position, prm)[:, None] * rot[:, 2, :]
        return self._rotor_wrench(w2, extra_wrench, extra_force)

    def _detect_contacts(self, events: list[ContactEvent], record: bool = True) -> None:
        points = p.getContactPoints(physicsClientId=self._client)
        if not points and not self._active:
            return
        owner = self._owner
        touching, near = set(), set()
        for point in points:
            key = _pair(owner.get(point[1]), owner.get(point[2]))
            if key is None:
                continue
            if point[8] <= 0.0:
                touching.add(key)
            elif point[8] < RELEASE_DISTANCE:
                near.add(key)
        active = {k: v for k, v in self._active.items() if k in touching or k in near}
        for key in sorted(touching - active.keys()):
            active[key] = self._step_count
            if record:
                events.append(ContactEvent(self._step_count, *key))
        self._active = active

    def set_obstacles(self, obstacles) -> None:
        """Make the world's obstacles ``obstacles`` (a sequence of ``scenario.Obstacle``).

        Bodies of obstacles that stay are kept, the others removed and the new ones built;
        contact indices follow the new order. Ongoing contacts with removed obstacles end.
        """
        obstacles = tuple(obstacles)
        if obstacles == self.obstacles:
            return
        cid = self._client
        kept = {}
        for o, body in zip(self.obstacles, self._obstacle_ids, strict=True):
            if o in obstacles and o not in kept:
                kept[o] = body
            else:
                p.removeBody(body, physicsClientId=cid)
        self._obstacle_ids = [kept.pop(o) if o in kept else self._create_obstacle(o)
                              for o in obstacles]
        self.obstacles = obstacles
        self._owner = {b: v for b, v in self._owner.items() if v[0] != 'obstacle'}
        self._owner.update({b: ('obstacle', i) for i, b in enumerate(self._obstacle_ids)})
        self._active = {k: v for k, v in self._active.items() if k[0] != DRONE_OBSTACLE}
        p.performCollisionDetection(physicsClientId=cid)

    # -- world building, images ------------------------------------------------------------

    def _create_ground(self) -> int:
        """Create the static ground plane at z = 0, shown as a grey floor with a 1 m grid."""
        cid = self._client
        collision = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        floor = p.createVisualShape(p.GEOM_BOX, halfExtents=[10.0, 10.0, 0.001],
                                    visualFramePosition=[0.0, 0.0, -0.001],
                                    rgbaColor=[0.85, 0.86, 0.88, 1.0], physicsClientId=cid)
        body = p.createMultiBody(0.0, collision, floor, physicsClientId=cid)
        # Grid lines: bodies without collision shapes (PyBullet keeps 16 visuals per body).
        lines = np.arange(-10.0, 10.5, 1.0)
        extents = [[0.006, 10.0, 0.0005]] * len(lines) + [[10.0, 0.006, 0.0005]] * len(lines)
        positions = [[x, 0.0, 0.0005] for x in lines] + [[0.0, y, 0.0005] for y in lines]
        for i in range(0, len(extents), 16):
            visual = p.createVisualShapeArray(
                shapeTypes=[p.GEOM_BOX] * len(extents[i:i + 16]), halfExtents=extents[i:i + 16],
                visualFramePositions=positions[i:i + 16], physicsClientId=cid)
            grid = p.createMultiBody(0.0, -1, visual, physicsClientId=cid)
            for index in range(len(extents[i:i + 16])):
                p.changeVisualShape(grid, -1, shapeIndex=index,
                                    rgbaColor=[0.6, 0.62, 0.66, 1.0], physicsClientId=cid)
        return body

    def _create_obstacle(self, o: Obstacle) -> int:
        cid = self._client
        colour = [0.9, 0.45, 0.1, 1.0]
        if o.shape == 'sphere':
            collision = p.createCollisionShape(p.GEOM_SPHERE, radius=o.radius,
                                               physicsClientId=cid)
            visual = p.createVisualShape(p.GEOM_SPHERE, radius=o.radius, rgbaColor=colour,
                                         physicsClientId=cid)
        elif o.shape == 'cylinder':
            collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=o.radius,
                                               height=o.height, physicsClientId=cid)
            visual = p.createVisualShape(p.GEOM_CYLINDER, radius=o.radius, length=o.height,
                                         rgbaColor=colour, physicsClientId=cid)
        else:
            raise ValueError(f'obstacle shape: unknown {o.shape!r}')
        return p.createMultiBody(0.0, collision, visual, list(o.centre), physicsClientId=cid)

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent; also done when garbage-collected)."""
        self._finalizer()
        self._client = None

    def __enter__(self) -> 'SwarmPhysics':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _disconnect(client_id: int) -> None:
    try:
        p.disconnect(physicsClientId=client_id)
    except p.error:
        pass


def _pair(first, second):
    """Canonical (kind, a, b) of a contact between two owned bodies, or None."""
    if first is None or second is None:
        return None
    if first[0] != 'drone':
        first, second = second, first
    if first[0] != 'drone':
        return None
    if second[0] == 'drone':
        a, b = sorted((first[1], second[1]))
        return (DRONE_DRONE, a, b)
    if second[0] == 'obstacle':
        return (DRONE_OBSTACLE, first[1], second[1])
    return (DRONE_GROUND, first[1], GROUND)


def _downwash(position: np.ndarray, prm: CF2X) -> np.ndarray:
    """(N,) vertical world-frame force [N] on each drone from the wakes of drones above it.

    gym-pybullet-drones' model: alpha = c1 (r_prop / (4 dz))^2, beta = c2 dz + c3,
    F = -alpha exp(-0.5 (d_xy / beta)^2), for dz > 0 and d_xy < 10 m.  Guards (ours): pairs
    closer in height than the collision length are skipped (a swarm at one altitude feels no
    phantom wake), and a wake pushes at most with the upper drone's maximum thrust.
    """
    c1, c2, c3 = prm.downwash_coeff
    dz = position[None, :, 2] - position[:, None, 2]  # (N, N): drone j above drone i
    dxy = np.linalg.norm(position[None, :, :2] - position[:, None, :2], axis=-1)
    valid = (dz > prm.collision_length) & (dxy < 10.0)
    dz = np.where(valid, dz, 1.0)
    alpha = c1 * (prm.prop_radius / (4.0 * dz)) ** 2
    beta = np.maximum(np.abs(c2 * dz + c3), 1e-3)
    force = np.minimum(alpha * np.exp(-0.5 * (dxy / beta) ** 2), prm.max_thrust)
    return -np.sum(np.where(valid, force, 0.0), axis=1)


def _as_positions(value) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0:
        raise ValueError(f'start_positions: expected shape (N, 3) with N >= 1, got {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError('start_positions: contains NaN or inf')
    return a.copy()


def _rows(value, shape, name, default) -> np.ndarray:
    if value is None:
        return np.tile(np.asarray(default, dtype=float), (shape[0], 1))
    a = np.asarray(value, dtype=float)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: expected finite values of shape {shape}, got {a.shape}')
    return a

