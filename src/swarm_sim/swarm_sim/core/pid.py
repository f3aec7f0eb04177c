"""DSL-style cascaded PID for Crazyflies, in velocity-tracking mode, vectorised over a swarm.

The cascade is UTIAS DSL's CF2.x controller (the ``DSLPIDControl`` of gym-pybullet-drones),
rewritten for N drones at once.  Per drone, with R the body-to-world rotation, m g the weight
and dt the PID period (all arrays (N, ...), no loop over drones):

1. Translational PID -> desired thrust vector [N] (velocity mode: no horizontal position
   error; the vertical one holds the altitude)::

       e_p = (0, 0, z* - z)                 e_v = v* - v
       I_p = clip(I_p + e_p dt, -(2, 2, 0.15), (2, 2, 0.15))
       F*  = Kp_f e_p + Ki_f I_p + Kd_f e_v + (0, 0, m g)

2. Collective thrust, projected on the current body z axis, as a motor command [PWM]::

       T   = max(0, F* . R e_z)
       u_T = (sqrt(T / (4 kf)) - c_rpm) / s_rpm

3. Desired attitude: body z along F*, heading from the yaw set-point psi*::

       z_d = F* / |F*|,   y_d = z_d x (cos psi*, sin psi*, 0) / |...|,   x_d = y_d x z_d
       R_d = [x_d y_d z_d]

4. Attitude PID -> torques [PWM units], with the rotation error from the skew part of
   R_d^T R and Euler-angle rates by finite difference (rpy wraps at +-pi)::

       e_R = vee(R_d^T R - R^T R_d)
       e_w = 0 - (rpy - rpy_prev) / dt
       I_R = clip(I_R - e_R dt, -(1, 1, 1500), (1, 1, 1500))
       tau = clip(-Kp_t e_R + Kd_t e_w + Ki_t I_R, -3200, 3200)

5. Mixer and motor model: ``pwm = clip(u_T + M tau, 20000, 65535)``,
   ``rpm = s_rpm pwm + c_rpm``, with M (4, 3) from the rotor layout of ``cf2x.CF2X``
   (each rotor's sign of y, -x, and spin, times 1/2, 1/2, 1); for the CF2X that is DSL's
   matrix [[-.5, -.5, -1], [-.5, .5, 1], [.5, .5, -1], [.5, -.5, 1]].

Gains: the force (outer-loop) gains, all limits and the motor model are DSL's figures
(docs/design.md).  The torque P and D gains are not: DSL's (70000, 70000, 60000) / (20000, 20000,
12000) were made for a fast inner loop, and sampled at 40 Hz with the torque held for the
period they make the attitude loop unstable (per-period rate gain a Kd dt = 4.9 for roll and
pitch, > 2; a = d(angular acceleration)/d(torque command) at hover).  In the simulator that
shows as a +-0.03 rad limit cycle bounded by the torque clip, a +-0.04 m/s velocity ripple and
6 to 15 cm of hover drift in 10 s.  The defaults (20000, 20000, 10000) / (5000, 5000, 3000)
give spectral radii 0.87 (roll, pitch) and 0.83 (yaw) at 40 Hz (stable from 40 to 240 Hz in
the simulator; 20 Hz is not) and leave the translational response as DSL's (0.5 m/s step:
t90 0.30 s, 16.5 % overshoot, 1 mm altitude error, against 0.33 s, 19.5 %, 1.3 mm measured
with DSL on gym-pybullet-drones).  ``DSL_GAINS`` holds DSL's
figures verbatim; with them this cascade reproduces those measured figures (0.33 s, 19.1 %,
1.3 mm) including the limit cycle.

Other differences from DSL's code, none of which changes the figures: the target rotation is
used as a matrix (DSL converts it to Euler angles and back), the previous rpy is taken from
the first state after ``reset`` (DSL starts from zeros, a derivative kick unless yaw is 0),
the Euler-rate difference is wrapped, and the yaw set-point defaults to the yaw at ``reset``.
The PID is pure NumPy: it never imports PyBullet.
"""

from dataclasses import dataclass, fields
import math

import numpy as np

from swarm_sim.core.cf2x import CF2X, DEFAULT_CF2X, quaternion_to_matrix


Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class PidGains:
    """Gains and limits of the DSL cascade.

    Defaults: DSL's CF2.x figures (docs/design.md) except the torque P and D gains, retuned for a
    40 Hz loop (see the module docstring); ``DSL_GAINS`` has DSL's verbatim.  Force gains act
    on errors in m, m s and m/s and give newtons; torque gains act on the rotation error
    (dimensionless), its integral and Euler rates [rad/s] and give PWM units.
    """

    p_force: Vec3 = (0.4, 0.4, 1.25)  # [N/m]
    i_force: Vec3 = (0.05, 0.05, 0.05)  # [N/(m s)]
    d_force: Vec3 = (0.2, 0.2, 0.5)  # [N/(m/s)]
    p_torque: Vec3 = (20000.0, 20000.0, 10000.0)  # DSL: (70000, 70000, 60000)
    i_torque: Vec3 = (0.0, 0.0, 500.0)
    d_torque: Vec3 = (5000.0, 5000.0, 3000.0)  # DSL: (20000, 20000, 12000)
    position_integral_limit: Vec3 = (2.0, 2.0, 0.15)  # [m s]
    attitude_integral_limit: Vec3 = (1.0, 1.0, 1500.0)  # [s]
    torque_limit: float = 3200.0  # [PWM]
    pwm_min: float = 20000.0
    pwm_max: float = 65535.0
    pwm_to_rpm_scale: float = 0.2685  # rpm = scale * pwm + offset
    pwm_to_rpm_offset: float = 4070.3

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if isinstance(value, tuple) and len(value) != 3:
                raise ValueError(f'PidGains.{f.name}: need 3 values (x, y, z), got {value!r}')
            if any(not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0
                   for v in values):
                raise ValueError(f'PidGains.{f.name}: values must be finite and >= 0, '
                                 f'got {value!r}')
        if not self.pwm_min < self.pwm_max:
            raise ValueError('PidGains: pwm_min must be < pwm_max')

    @property
    def rpm_min(self) -> float:
        """Lowest rotor speed the PID commands [rpm]."""
        return self.pwm_to_rpm_scale * self.pwm_min + self.pwm_to_rpm_offset

    @property
    def rpm_max(self) -> float:
        """Highest rotor speed the PID commands [rpm]."""
        return self.pwm_to_rpm_scale * self.pwm_max + self.pwm_to_rpm_offset


DEFAULT_GAINS = PidGains()
# DSL's figures verbatim (docs/design.md): stable for fast loops, a limit cycle at 40 Hz.
DSL_GAINS = PidGains(p_torque=(70000.0, 70000.0, 60000.0), d_torque=(20000.0, 20000.0, 12000.0))


def _per_drone(value, n: int, name: str) -> np.ndarray:
    """Return a scalar or (n,) argument as an (n,) float array."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f'{name}: expected a scalar or shape ({n},), got {a.shape}')
    return a


def mixer_matrix(params: CF2X = DEFAULT_CF2X) -> np.ndarray:
    """(4, 3) map from (roll, pitch, yaw) torque commands to per-rotor PWM offsets."""
    xy = np.asarray(params.rotor_xy, dtype=float)
    spin = np.asarray(params.rotor_spin, dtype=float)
    return np.column_stack([0.5 * np.sign(xy[:, 1]), -0.5 * np.sign(xy[:, 0]), spin])


class VelocityPid:
    """Velocity-tracking DSL cascade for ``n_drones`` drones; state is kept per drone.

    ``pid_hz`` sets the default period ``dt``.  Integrators, the previous rpy and the held
    yaw are per drone and are (re)initialised by ``reset``.
    """

    def __init__(self, n_drones: int, gains: PidGains = DEFAULT_GAINS,
                 params: CF2X = DEFAULT_CF2X, pid_hz: float = 40.0):
        if n_drones < 1:
            raise ValueError(f'n_drones: must be >= 1, got {n_drones}')
        if not pid_hz > 0:
            raise ValueError(f'pid_hz: must be > 0, got {pid_hz}')
        self.n_drones = int(n_drones)
        self.gains = gains
        self.params = params
        self.dt = 1.0 / pid_hz
        g = gains
        self._kp_f, self._ki_f, self._kd_f = (np.asarray(k) for k in (g.p_force, g.i_force,
                                                                       g.d_force))
        self._kp_t, self._ki_t, self._kd_t = (np.asarray(k) for k in (g.p_torque, g.i_torque,
                                                                       g.d_torque))
        self._int_p_lim = np.asarray(g.position_integral_limit)
        self._int_r_lim = np.asarray(g.attitude_integral_limit)
        self._mixer_t = mixer_matrix(params).T.copy()  # (3, 4)
        n = self.n_drones
        self._int_p = np.zeros((n, 3))
        self._int_r = np.zeros((n, 3))
        self._last_rpy = np.zeros((n, 3))
        self._yaw_hold = np.zeros(n)
        self._fresh = np.ones(n, dtype=bool)

    @property
    def hover_rpm(self) -> float:
        """Rotor speed that carries the weight [rpm]."""
        return self.params.hover_rpm

    def reset(self, mask=None) -> None:
        """Clear integrators, previous rpy and held yaw of the drones in ``mask`` (all: None).

        ``mask`` is a boolean array (N,) or an index array.  The next ``compute`` of those
        drones takes its previous rpy and its held yaw from the state it is given.
        """
        sel = slice(None) if mask is None else np.asarray(mask)
        self._int_p[sel] = 0.0
        self._int_r[sel] = 0.0
        self._fresh[sel] = True

    def compute(self, state, target_velocity, target_altitude=None, target_yaw=None,
                dt: float | None = None) -> np.ndarray:
        """Rotor speeds (N, 4) [rpm] that track the velocity set-points.

        ``state`` has ``position`` (N, 3) [m], ``quaternion`` (N, 4) xyzw and ``velocity``
        (N, 3) [m/s] (and optionally ``rpy`` (N, 3)), e.g. ``physics.SwarmState``.
        ``target_velocity`` (N, 2) or (N, 3) [m/s], world frame (vz 0 when absent);
        ``target_altitude`` (N,) or scalar [m], None for no altitude hold (z then tracks vz
        only); ``target_yaw`` (N,) or scalar [rad], None to hold the yaw found at ``reset``;
        ``dt`` [s] defaults to 1 / pid_hz.
        """
        dt = self.dt if dt is None else float(dt)
        n, g, prm = self.n_drones, self.gains, self.params
        pos = np.asarray(state.position, dtype=float)
        quat = np.asarray(state.quaternion, dtype=float)
        vel = np.asarray(state.velocity, dtype=float)
        if pos.shape != (n, 3) or quat.shape != (n, 4) or vel.shape != (n, 3):
            raise ValueError(f'state: expected position (N, 3), quaternion (N, 4), velocity '
                             f'(N, 3) with N = {n}, got {pos.shape}, {quat.shape}, {vel.shape}')
        rot = quaternion_to_matrix(quat)  # (N, 3, 3), columns: body axes in the world
        rpy = getattr(state, 'rpy', None)
        rpy = _rpy_from_matrix(rot) if rpy is None else np.asarray(rpy, dtype=float)
        v_target = np.asarray(target_velocity, dtype=float)
        if v_target.shape == (n, 2):
            v_target = np.column_stack([v_target, np.zeros(n)])
        elif v_target.shape != (n, 3):
            raise ValueError(f'target_velocity: expected ({n}, 2) or ({n}, 3), '
                             f'got {v_target.shape}')
        if self._fresh.any():
            fresh = self._fresh
            self._last_rpy[fresh] = rpy[fresh]
            self._yaw_hold[fresh] = rpy[fresh, 2]
            self._fresh[:] = False
        yaw = self._yaw_hold if target_yaw is None else _per_drone(target_yaw, n, 'target_yaw')

        # 1. Translational PID -> desired thrust vector [N].
        pos_e = np.zeros((n, 3))
        if target_altitude is not None:
            pos_e[:, 2] = _per_drone(target_altitude, n, 'target_altitude') - pos[:, 2]
        lim = self._int_p_lim
        self._int_p = np.minimum(np.maximum(self._int_p + pos_e * dt, -lim), lim)
        force = self._kp_f * pos_e + self._ki_f * self._int_p + self._kd_f * (v_target - vel)
        force[:, 2] += prm.weight

        # 2. Collective thrust along the current body z, as PWM. Sums and products are written
        #    out, in the order DronePid uses, so that both give the same numbers.
        fx, fy, fz = force[:, 0], force[:, 1], force[:, 2]
        r00, r01, r02 = rot[:, 0, 0], rot[:, 0, 1], rot[:, 0, 2]
        r10, r11, r12 = rot[:, 1, 0], rot[:, 1, 1], rot[:, 1, 2]
        r20, r21, r22 = rot[:, 2, 0], rot[:, 2, 1], rot[:, 2, 2]
        thrust = np.maximum(0.0, fx * r02 + fy * r12 + fz * r22)
        u_thrust = (np.sqrt(thrust / (4.0 * prm.kf)) - g.pwm_to_rpm_offset) \
            / g.pwm_to_rpm_scale

        # 3. Desired attitude R_d = [x_d y_d z_d].
        inv = 1.0 / np.maximum(np.sqrt(fx * fx + fy * fy + fz * fz), 1e-12)
        zx, zy, zz = fx * inv, fy * inv, fz * inv
        cos_yaw, sin_yaw = np.cos(yaw), np.sin(yaw)
        yx, yy, yz = -zz * sin_yaw, zz * cos_yaw, zx * sin_yaw - zy * cos_yaw  # z_d x heading
        inv = 1.0 / np.maximum(np.sqrt(yx * yx + yy * yy + yz * yz), 1e-12)
        yx, yy, yz = yx * inv, yy * inv, yz * inv
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx  # y_d x z_d

        # 4. Attitude PID -> torques [PWM units]. The rotation error is the skew part of
        #    R_d^T R, whose (i, j) entry is column i of R_d dotted with column j of R.
        rot_e = np.empty((n, 3))
        rot_e[:, 0] = (zx * r01 + zy * r11 + zz * r21) - (yx * r02 + yy * r12 + yz * r22)
        rot_e[:, 1] = (xx * r02 + xy * r12 + xz * r22) - (zx * r00 + zy * r10 + zz * r20)
        rot_e[:, 2] = (yx * r00 + yy * r10 + yz * r20) - (xx * r01 + xy * r11 + xz * r21)
        d_rpy = np.mod(rpy - self._last_rpy + math.pi, 2.0 * math.pi) - math.pi
        self._last_rpy = rpy.copy()
        lim = self._int_r_lim
        self._int_r = np.minimum(np.maximum(self._int_r - rot_e * dt, -lim), lim)
        torque = -self._kp_t * rot_e - self._kd_t * (d_rpy / dt) + self._ki_t * self._int_r
        torque = np.minimum(np.maximum(torque, -g.torque_limit), g.torque_limit)

        # 5. Mixer, PWM limits, PWM -> rpm.
        m = self._mixer_t
        mixed = torque[:, 0:1] * m[0] + torque[:, 1:2] * m[1] + torque[:, 2:3] * m[2]
        pwm = np.minimum(np.maximum(u_thrust[:, None] + mixed, g.pwm_min), g.pwm_max)
        return g.pwm_to_rpm_scale * pwm + g.pwm_to_rpm_offset



class DronePid:
    """The cascade of :class:`VelocityPid` for one drone, in plain Python floats.

    A PID node (and the in-process runner, which mirrors the nodes) computes one drone at a
    time, where NumPy's per-call overhead is most of the cost: this is the same arithmetic in
    the same order on floats, about 4x faster. It agrees with ``VelocityPid(1)`` to rounding
    (the trigonometry comes from ``math`` rather than NumPy's vectorised routines).
    """

    def __init__(self, gains: PidGains = DEFAULT_GAINS, params: CF2X = DEFAULT_CF2X,
                 pid_hz: float = 40.0):
        if not pid_hz > 0:
            raise ValueError(f'pid_hz: must be > 0, got {pid_hz}')
        self.gains, self.params, self.dt = gains, params, 1.0 / pid_hz
        self._mixer = mixer_matrix(params).tolist()   # (4, 3): rotor j <- (roll, pitch, yaw)
        self.reset()

    def reset(self) -> None:
        """Clear integrators, previous rpy and held yaw (taken from the next state)."""
        self._int_p = [0.0, 0.0, 0.0]
        self._int_r = [0.0, 0.0, 0.0]
        self._last_rpy = None
        self._yaw_hold = 0.0

    def compute(self, position, quaternion, velocity, target_velocity,
                target_altitude=None) -> list[float]:
        """Rotor speeds [rpm] (4 floats) that track the velocity set-point.

        ``position`` (3) [m], ``quaternion`` (4) xyzw, ``velocity`` (3) [m/s]: sequences of
        numbers; ``target_velocity`` (vx, vy) [m/s], world frame; ``target_altitude`` [m],
        None for no altitude hold. The yaw is held at its value after ``reset``.
        """
        g, prm, dt = self.gains, self.params, self.dt
        pz = float(position[2])
        qx, qy, qz, qw = map(float, quaternion)
        vel = tuple(map(float, velocity))
        tv = (float(target_velocity[0]), float(target_velocity[1]), 0.0)
        # Body-to-world rotation (cf2x.quaternion_to_matrix) and rpy (ZYX).
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx, wy, wz = qw * qx, qw * qy, qw * qz
        r00, r01, r02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
        r10, r11, r12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
        r20, r21, r22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
        rpy = (math.atan2(r21, r22), math.asin(min(max(-r20, -1.0), 1.0)),
               math.atan2(r10, r00))
        if self._last_rpy is None:
            self._last_rpy, self._yaw_hold = rpy, rpy[2]

        # 1. Translational PID -> desired thrust vector [N].
        pos_e = (0.0, 0.0, 0.0 if target_altitude is None else float(target_altitude) - pz)
        lim, kp, ki, kd = g.position_integral_limit, g.p_force, g.i_force, g.d_force
        self._int_p = [min(max(self._int_p[k] + pos_e[k] * dt, -lim[k]), lim[k])
                       for k in range(3)]
        fx, fy, fz = (kp[k] * pos_e[k] + ki[k] * self._int_p[k] + kd[k] * (tv[k] - vel[k])
                      for k in range(3))
        fz += prm.weight

        # 2. Collective thrust along the current body z, as PWM.
        thrust = max(0.0, fx * r02 + fy * r12 + fz * r22)
        u_thrust = (math.sqrt(thrust / (4.0 * prm.kf)) - g.pwm_to_rpm_offset) \
            / g.pwm_to_rpm_scale

        # 3. Desired attitude R_d = [x_d y_d z_d].
        inv = 1.0 / max(math.sqrt(fx * fx + fy * fy + fz * fz), 1e-12)
        zx, zy, zz = fx * inv, fy * inv, fz * inv
        cos_yaw, sin_yaw = math.cos(self._yaw_hold), math.sin(self._yaw_hold)
        yx, yy, yz = -zz * sin_yaw, zz * cos_yaw, zx * sin_yaw - zy * cos_yaw
        inv = 1.0 / max(math.sqrt(yx * yx + yy * yy + yz * yz), 1e-12)
        yx, yy, yz = yx * inv, yy * inv, yz * inv
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx

        # 4. Attitude PID -> torques [PWM units].
        rot_e = ((zx * r01 + zy * r11 + zz * r21) - (yx * r02 + yy * r12 + yz * r22),
                 (xx * r02 + xy * r12 + xz * r22) - (zx * r00 + zy * r10 + zz * r20),
                 (yx * r00 + yy * r10 + yz * r20) - (xx * r01 + xy * r11 + xz * r21))
        d_rpy = [(rpy[k] - self._last_rpy[k] + math.pi) % (2.0 * math.pi) - math.pi
                 for k in range(3)]
        self._last_rpy = rpy
        lim, kp, ki, kd = g.attitude_integral_limit, g.p_torque, g.i_torque, g.d_torque
        self._int_r = [min(max(self._int_r[k] - rot_e[k] * dt, -lim[k]), lim[k])
                       for k in range(3)]
        t0, t1, t2 = (min(max(-kp[k] * rot_e[k] - kd[k] * (d_rpy[k] / dt)
                              + ki[k] * self._int_r[k], -g.torque_limit), g.torque_limit)
                      for k in range(3))

        # 5. Mixer, PWM limits, PWM -> rpm.
        return [g.pwm_to_rpm_scale * min(max(u_thrust + (t0 * m0 + t1 * m1 + t2 * m2),
                                             g.pwm_min), g.pwm_max) + g.pwm_to_rpm_offset
                for m0, m1, m2 in self._mixer]


def _rpy_from_matrix(rot):
    """Roll, pitch, yaw (N, 3) [rad] of body-to-world rotations (N, 3, 3) (ZYX convention)."""
    return np.column_stack([np.arctan2(rot[:, 2, 1], rot[:, 2, 2]),
                            np.arcsin(np.clip(-rot[:, 2, 0], -1.0, 1.0)),
                            np.arctan2(rot[:, 1, 0], rot[:, 0, 0])])
