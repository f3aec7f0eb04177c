"""Guards of the per-drone loop, shared by the ROS nodes and the in-process runner (no ROS).

The speed clip, the PID side's setpoint failsafe, and the checks that order input stamps and
ids. Keeping them in one place is what makes a lockstep ROS run and an in-process run of the
same scenario and seed fly the same trajectories.
"""

import math

import numpy as np

from swarm_sim.core.arrays import MessageError


HOLD_GAIN = 1.0        # [1/s] failsafe position hold: v = HOLD_GAIN * (hold - p)
HOLD_MAX_SPEED = 0.5   # [m/s]


def clip_speed(velocity, max_speed):
    """Return ``velocity`` (2,) scaled down to at most ``max_speed`` [m/s] (0: no clip).

    A non-finite velocity becomes zero.
    """
    velocity = np.asarray(velocity, dtype=float)
    if not all(map(math.isfinite, velocity.tolist())):   # np.isfinite: 10x the time
        return np.zeros(2)
    speed = math.hypot(velocity[0], velocity[1])
    if max_speed > 0 and speed > max_speed:
        return velocity * (max_speed / speed)
    return velocity


class SetpointGuard:
    """The PID side's failsafe: fresh setpoints pass (clamped), stale ones mean hover in place.

    ``setpoint_timeout_s`` [s sim time]; ``max_speed`` [m/s] clamps what is applied.
    """

    def __init__(self, setpoint_timeout_s=0.5, max_speed=2.0):
        self.setpoint_timeout_ns = int(round(setpoint_timeout_s * 1e9))
        self.max_speed = max_speed
        self.setpoint = None   # (stamp_ns, (2,) [m/s])
        self.hold = None       # (2,) [m] position held while the setpoint is stale

    def set(self, stamp_ns, velocity):
        """Take a new setpoint stamped ``stamp_ns``; older than the current one is ignored."""
        if self.setpoint is None or stamp_ns >= self.setpoint[0]:
            self.setpoint = (int(stamp_ns), clip_speed(velocity, self.max_speed))

    @property
    def holding(self):
        """Whether the last target was the failsafe's (hold position), not a setpoint."""
        return self.hold is not None

    def target(self, stamp_ns, position_xy):
        """Return the horizontal velocity target (2,) [m/s] for the state at ``stamp_ns``."""
        if self.setpoint is not None and \
                stamp_ns - self.setpoint[0] <= self.setpoint_timeout_ns:
            self.hold = None
            return self.setpoint[1]
        if self.hold is None:
            self.hold = np.array(position_xy[:2], dtype=float)
        return clip_speed(HOLD_GAIN * (self.hold - position_xy[:2]), HOLD_MAX_SPEED)


class PlanHold:
    """Holds a drone's horizontal position while it takes off or lands (it does not steer).

    The point held is where the drone was on the first PID step it stopped steering; it is
    forgotten once the drone steers again. Its target is the failsafe's hover-in-place.
    """

    def __init__(self):
        self.hold = None   # (2,) [m]

    def target(self, steers, velocity, position_xy):
        """Return the velocity target (2,) [m/s]: ``velocity`` while ``steers``, else the hold."""
        if steers:
            self.hold = None
            return velocity
        if self.hold is None:
            self.hold = np.array(position_xy[:2], dtype=float)
        return clip_speed(HOLD_GAIN * (self.hold - position_xy[:2]), HOLD_MAX_SPEED)


class StampGate:
    """Orders the stamps of one input stream: in order, a duplicate, a new episode, or rejected.

    A stamp older than the newest is stale, unless it is 0: the first step of a new episode
    after a reset. A stamp more than ``max_jump_ns`` ahead of the newest is rejected unless the
    next one follows it within ``max_jump_ns``. Either way the gate follows the stream when it
    really moved (a restarted source, an outage, a garbage stamp taken as the newest): stale
    stamps that keep increasing for ``max_jump_ns`` take over. So one garbage message costs at
    most ``max_jump_ns`` worth of good ones, wherever it comes. Negative stamps, and with
    ``period_ns`` stamps that are not a multiple of it (off the stream's time grid), are
    rejected.
    """

    ACCEPT, DUPLICATE, NEW_EPISODE, STALE, JUMP, OFF_GRID = 'accept', 'duplicate', \
        'new episode', 'stale', 'jump', 'off the time grid'
    REJECTED = (STALE, JUMP, OFF_GRID)

    def __init__(self, max_jump_ns, period_ns=None):
        self.max_jump_ns = int(max_jump_ns)
        self.period_ns = period_ns
        self.newest = None       # [ns] newest accepted stamp
        self._candidate = None   # [ns] the last rejected jump, confirmed by a successor
        self._behind = None      # [first, last] of increasing stale stamps [ns]

    def _take(self, t, result):
        self.newest, self._candidate, self._behind = t, None, None
        return result

    def check(self, stamp_ns):
        """Classify ``stamp_ns`` (int [ns]); ACCEPT and NEW_EPISODE make it the newest."""
        t = int(stamp_ns)
        if t < 0:
            return self.STALE
        if self.period_ns and t % self.period_ns:
            return self.OFF_GRID
        if self.newest is None:
            return self._take(t, self.ACCEPT)
        if t == self.newest:
            return self.DUPLICATE
        if t < self.newest:
            if t == 0:
                return self._take(0, self.NEW_EPISODE)
            behind = self._behind
            if behind is not None and 0 < t - behind[1] <= self.max_jump_ns:
                behind[1] = t
                if t - behind[0] >= self.max_jump_ns:
                    return self._take(t, self.ACCEPT)
            else:
                self._behind = [t, t]
            return self.STALE
        if t - self.newest > self.max_jump_ns:
            previous, self._candidate = self._candidate, t
            if previous is None or not 0 < t - previous <= self.max_jump_ns:
                return self.JUMP
        return self._take(t, self.ACCEPT)


class IdGuard:
    """The drone ids of one state stream: the first accepted set holds until a new episode.

    A message that names other drones (an unknown id, one missing, another order) is garbage in
    a swarm whose size is fixed per simulator run.
    """

    def __init__(self):
        self.ids = None

    def check(self, ids, new_episode=False):
        """Raise MessageError if ``ids`` differ from the stream's ids.

        The first ids, and a new episode's, become the stream's.
        """
        if self.ids is None or new_episode:
            self.ids = np.array(ids, copy=True)
        elif not np.array_equal(ids, self.ids):
            raise MessageError(f"ids {np.asarray(ids).tolist()[:8]} are not the swarm's "
                               f'{self.ids.tolist()[:8]}')
