"""Crazyflie 2.x (CF2X, 'X' rotor layout) vehicle model: constants, frames and the PyBullet body.

Frames: world is ENU; the body frame has x forward, y left, z up (thrust along +z), with its
origin at the centre of mass, which is also the centre of the collision cylinder.  Quaternions
are (x, y, z, w), PyBullet's order; roll, pitch, yaw are PyBullet's (extrinsic x-y-z) angles.

Rotor order and positions follow gym-pybullet-drones' CF2X description (the official Crazyflie
motor order), seen from above with +x (front) up the page and +y to the left::

        3 (+d, +d)   0 (+d, -d)
                  [ ]                 d = 0.028 m, arm = sqrt(2) d = 0.0397 m
        2 (-d, +d)   1 (-d, -d)

Rotor i makes the thrust f_i = kf w_i^2 along body +z and the reaction (drag) torque
s_i km w_i^2 about body z, with spin signs s = (-1, +1, -1, +1).  The wrench on the body is
therefore ``wrench = A @ w^2`` with (``wrench_matrix``)::

    T     = kf sum_i w_i^2
    tau_x = kf sum_i  y_i w_i^2
    tau_y = kf sum_i -x_i w_i^2
    tau_z = km sum_i  s_i w_i^2

Body construction (``create_cf2x_body``): ``createMultiBody`` with a single base link (no
propeller links): collision cylinder r 0.06 m, length 0.025 m; visual shape made of a hull,
two arms and four rotor discs; mass from ``CF2X``; ``changeDynamics`` then sets the inertia
diagonal (PyBullet would otherwise derive it from the cylinder), zero linear/angular damping
(PyBullet's default 0.04 would bend a free fall off g) and disables sleeping.  One rigid body
per drone is enough because the rotor forces are reduced to one net force and one torque per
drone per step (see ``physics.py``).  ``useMaximalCoordinates`` is not used: with it,
``localInertiaDiagonal`` breaks the body (velocities go to inf in PyBullet 3.2.7).
"""

from dataclasses import dataclass, field
import math

import numpy as np


@dataclass(frozen=True)
class CF2X:
    """Physical constants of the Crazyflie 2.x in the X configuration (SI units, rpm).

    Figures from docs/design.md (gym-pybullet-drones' ``cf2x.urdf``); the aerodynamic coefficients
    (ground effect, drag, downwash) are that description's too and only matter when the
    matching physics option is switched on.
    """

    mass: float = 0.027  # [kg]
    arm: float = 0.0397  # [m] centre to rotor axis
    inertia: tuple[float, float, float] = (1.4e-5, 1.4e-5, 2.17e-5)  # [kg m^2] ixx, iyy, izz
    kf: float = 3.16e-10  # [N / rpm^2] thrust coefficient
    km: float = 7.94e-12  # [N m / rpm^2] rotor drag torque coefficient
    thrust_to_weight: float = 2.25
    g: float = 9.8  # [m/s^2]
    collision_radius: float = 0.06  # [m] collision cylinder, includes the propeller discs
    collision_length: float = 0.025  # [m]
    # (4, 2) rotor positions in the body frame [m], in motor order 0..3 (see the module doc).
    rotor_xy: tuple[tuple[float, float], ...] = (
        (0.028, -0.028), (-0.028, -0.028), (-0.028, 0.028), (0.028, 0.028))
    rotor_spin: tuple[int, ...] = (-1, 1, -1, 1)  # sign of each rotor's reaction torque on +z
    prop_radius: float = 2.31348e-2  # [m]
    ground_effect_coeff: float = 11.36859
    drag_coeff: tuple[float, float, float] = (9.1785e-7, 9.1785e-7, 10.311e-7)  # [N s / (m rad)]
    downwash_coeff: tuple[float, float, float] = (2267.18, 0.16, -0.11)
    _wrench: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.mass <= 0 or self.kf <= 0 or self.km <= 0 or self.g <= 0:
            raise ValueError('CF2X: mass, kf, km and g must be > 0')
        if len(self.rotor_xy) != 4 or len(self.rotor_spin) != 4 or len(self.inertia) != 3:
            raise ValueError('CF2X: need 4 rotor positions, 4 spin signs and 3 inertia values')
        xy = np.asarray(self.rotor_xy, dtype=float)
        wrench = np.stack([
            np.full(4, self.kf),
            self.kf * xy[:, 1],
            -self.kf * xy[:, 0],
            self.km * np.asarray(self.rotor_spin, dtype=float),
        ])
        wrench.setflags(write=False)
        object.__setattr__(self, '_wrench', wrench)

    @property
    def weight(self) -> float:
        """Weight m g [N]."""
        return self.mass * self.g

    @property
    def hover_rpm(self) -> float:
        """Rotor speed at which the four rotors carry the weight [rpm] (about 14468)."""
        return math.sqrt(self.weight / (4.0 * self.kf))

    @property
    def max_rpm(self) -> float:
        """Rotor speed giving the thrust-to-weight ratio [rpm] (about 21703)."""
        return math.sqrt(self.thrust_to_weight * self.weight / (4.0 * self.kf))

    @property
    def max_thrust(self) -> float:
        """Total thrust of the four rotors at ``max_rpm`` [N]."""
        return 4.0 * self.kf * self.max_rpm ** 2

    @property
    def ground_effect_clip(self) -> float:
        """Rotor height below which the ground-effect model is held constant [m]."""
        return 0.25 * self.prop_radius * math.sqrt(
            15.0 * self.max_rpm ** 2 * self.kf * self.ground_effect_coeff / self.max_thrust)

    @property
    def wrench_matrix(self) -> np.ndarray:
        """(4, 4) map from squared rotor speeds [rpm^2] to (T [N], tau_x, tau_y, tau_z [N m])."""
        return self._wrench


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3), body to world, from unit quaternions (..., 4) xyzw."""
    q = np.asarray(quaternion, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1.0 - 2.0 * (yy + zz)
    r[..., 0, 1] = 2.0 * (xy - wz)
    r[..., 0, 2] = 2.0 * (xz + wy)
    r[..., 1, 0] = 2.0 * (xy + wz)
    r[..., 1, 1] = 1.0 - 2.0 * (xx + zz)
    r[..., 1, 2] = 2.0 * (yz - wx)
    r[..., 2, 0] = 2.0 * (xz - wy)
    r[..., 2, 1] = 2.0 * (yz + wx)
    r[..., 2, 2] = 1.0 - 2.0 * (xx + yy)
    return r


def quaternion_to_rpy(quaternion: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (..., 3) [rad] as ``p.getEulerFromQuaternion``, from quaternions xyzw."""
    q = np.asarray(quaternion, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


DEFAULT_CF2X = CF2X()


def create_cf2x_shapes(client_id: int, params: CF2X = DEFAULT_CF2X) -> tuple[int, int]:
    """Create the collision and visual shapes of one CF2X in a client; returns their ids.

    The shapes can be shared by every drone of that client.
    """
    import pybullet as p  # Imported here so the PID core runs where PyBullet is absent.

    collision = p.createCollisionShape(
        p.GEOM_CYLINDER, radius=params.collision_radius, height=params.collision_length,
        physicsClientId=client_id)
    half_arm = params.arm
    arm_yaw = [p.getQuaternionFromEuler([0.0, 0.0, a]) for a in (math.pi / 4, -math.pi / 4)]
    types = [p.GEOM_BOX, p.GEOM_BOX, p.GEOM_BOX]
    extents = [[0.016, 0.012, 0.006], [half_arm, 0.003, 0.002], [half_arm, 0.003, 0.002]]
    radii = [0.0, 0.0, 0.0]
    lengths = [0.0, 0.0, 0.0]
    positions = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    orientations = [[0.0, 0.0, 0.0, 1.0], list(arm_yaw[0]), list(arm_yaw[1])]
    for x, y in params.rotor_xy:
        types.append(p.GEOM_CYLINDER)
        extents.append([0.0, 0.0, 0.0])
        radii.append(params.prop_radius)
        lengths.append(0.003)
        positions.append([x, y, 0.006])
        orientations.append([0.0, 0.0, 0.0, 1.0])
    visual = p.createVisualShapeArray(
        shapeTypes=types, halfExtents=extents, radii=radii, lengths=lengths,
        visualFramePositions=positions, visualFrameOrientations=orientations,
        physicsClientId=client_id)
    return collision, visual


def _part_colours(params: CF2X) -> list[tuple[float, float, float, float]]:
    # Hull, two arms, then the rotors: front rotors red, rear blue, so heading shows in images.
    hull, arm = (0.15, 0.15, 0.2, 1.0), (0.3, 0.3, 0.35, 1.0)
    rotors = [(0.85, 0.2, 0.2, 1.0) if x > 0 else (0.2, 0.35, 0.85, 1.0)
              for x, _ in params.rotor_xy]
    return [hull, arm, arm, *rotors]


def create_cf2x_body(client_id: int, position, orientation=(0.0, 0.0, 0.0, 1.0),
                     params: CF2X = DEFAULT_CF2X, shapes: tuple[int, int] | None = None) -> int:
    """Create one CF2X as a single-link PyBullet multibody; returns its body id.

    ``position`` (3,) [m] and ``orientation`` (4,) xyzw give the pose of the centre of mass.
    ``shapes`` from ``create_cf2x_shapes`` (created here when None).
    """
    import pybullet as p

    collision, visual = shapes if shapes is not None else create_cf2x_shapes(client_id, params)
    body = p.createMultiBody(
        baseMass=params.mass, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
        basePosition=list(position), baseOrientation=list(orientation),
        physicsClientId=client_id)
    p.changeDynamics(
        body, -1, localInertiaDiagonal=list(params.inertia), linearDamping=0.0,
        angularDamping=0.0, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
        physicsClientId=client_id)
    if visual >= 0:
        for index, colour in enumerate(_part_colours(params)):
            p.changeVisualShape(body, -1, shapeIndex=index, rgbaColor=colour,
                                physicsClientId=client_id)
    return body
