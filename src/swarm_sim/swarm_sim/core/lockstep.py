"""The wait, timeout and watchdog decisions of the nodes, on the caller's clock (no ROS).

Each class here holds the state of one wait and answers "go on, wait, re-send or give up?" for a
time ``now`` [s] that the caller passes in. The nodes pass ``time.monotonic()``; the unit tests
pass numbers, so every timeout is tested without rclpy and without sleeping.

- :class:`StepBarrier`: the simulator's lockstep barrier. A step advances once every drone that
  is live (its PID is up) and responsive has sent its motor command for the step; a drone that
  lets a step time out is not waited for again until it answers; the state is re-sent while
  nothing comes.
- :class:`TickMonitor`: the simulator's real-time pacing (intervals between ticks, missed
  periods).
- :class:`CommandWait`: a PID node's wait on a controller tick for that tick's ``cmd_vel``, and
  whether its controller is up, gone, or not discovered yet.
- :class:`SilenceWatch`: every node's watchdog on its input from the simulator.
- :class:`ReadyRoster`: which nodes of the drones' flight stacks said they are ready, and which
  the start of the episode still waits for.
"""

import numpy as np


class StepBarrier:
    """The simulator's lockstep barrier over the motor commands of ``n`` drones.

    Args:
        n: number of drones.
        step_timeout_s: longest wait for a step's commands [s wall].
        first_step_timeout_s: the same for step 0, while the nodes may still be discovering each
            other (the longer of the two applies) [s wall].
        resend_s: re-publish the current state after this long without progress [s wall].
        startup_timeout_s: start the episode after this long even if not every drone's PID
            is connected [s wall].
        live_check_s: how often to ask the graph which PIDs are up [s wall].
        now: the time of creation, from which ``startup_timeout_s`` counts [s wall].

    """

    WAIT, ADVANCE, GIVE_UP, RESEND = 'wait', 'advance', 'give up', 'resend'

    def __init__(self, n, step_timeout_s, first_step_timeout_s, resend_s, startup_timeout_s=30.0,
                 live_check_s=0.2, now=0.0):
        self.step_timeout_s = float(step_timeout_s)
        self.first_step_timeout_s = float(first_step_timeout_s)
        self.resend_s = float(resend_s)
        self.startup_timeout_s = float(startup_timeout_s)
        self.live_check_s = float(live_check_s)
        self.received = np.zeros(n, dtype=bool)      # this step's command came
        self.live = np.ones(n, dtype=bool)           # the drone's PID is up
        self.unresponsive = np.zeros(n, dtype=bool)  # let a step time out; not waited for
        self.step_started = None    # [s] when the current step's wait began
        self.last_publish = None    # [s] when the state was last published (None: never)
        self._created = now
        self._live_checked = None

    # -- episode and steps ------------------------------------------------------------------

    def reset(self, now):
        """Start a new episode at step 0 (every drone waited for again)."""
        self.received[:] = False
        self.unresponsive[:] = False
        self.step_started = now
        self.last_publish = None

    def start_due(self, now, ready):
        """Return whether the episode should start: every PID ``ready``, or the wait is over."""
        return bool(ready) or now - self._created > self.startup_timeout_s

    def begin_wait(self, now):
        """Start the current step's wait at ``now`` (the episode's first step, once started)."""
        self.step_started = now

    def advanced(self, now):
        """Note that the simulator stepped: the next step's wait begins."""
        self.received[:] = False
        self.step_started = now

    def published(self, now):
        """Note that the state was published at ``now``."""
        self.last_publish = now

    # -- inputs -----------------------------------------------------------------------------

    def answers_again(self, drone, command_step, step):
        """Return True if ``drone``, not waited for, answers again (waited for from now on).

        A command for the current step or the one before counts: the drone keeps up again.
        """
        if self.unresponsive[drone] and command_step >= step - 1:
            self.unresponsive[drone] = False
            return True
        return False

    def arrived(self, drone):
        """Note that ``drone``'s command for the current step came (its PID is up)."""
        self.received[drone] = True
        self.live[drone] = True

    def live_check_due(self, now):
        """Return whether to ask the graph which of :meth:`waiting_for` 's PIDs are up.

        Only a step that has waited ``live_check_s`` asks, and then once per ``live_check_s``:
        a graph query walks every endpoint of the graph, and a step whose commands all come
        in time needs none (a PID that answers is up, :meth:`arrived`).
        """
        if self.step_started is None or now - self.step_started <= self.live_check_s:
            return False
        return self._live_checked is None or now - self._live_checked > self.live_check_s

    def waiting_for(self):
        """Return the drones (ids) this step still waits for: live, responsive, no command."""
        return np.flatnonzero(~self.received & self.live & ~self.unresponsive)

    def set_live(self, live, now, drones=None):
        """Take the graph's answer: whether each of ``drones`` (all: None) has its PID up."""
        if drones is None:
            self.live = np.array(live, dtype=bool)
        else:
            self.live[np.asarray(drones, dtype=int)] = np.asarray(live, dtype=bool)
        self._live_checked = now

    # -- decisions --------------------------------------------------------------------------

    def all_in(self):
        """Return whether every drone waited for has sent its command for this step."""
        return bool(np.all(self.received | ~self.live | self.unresponsive))

    def timeout_s(self, step):
        """Return the wait for ``step``'s commands [s]: longer for step 0 (discovery)."""
        if step:
            return self.step_timeout_s
        return max(self.step_timeout_s, self.first_step_timeout_s)

    def resend_due(self, now):
        """Return whether the state should be published again (nothing for ``resend_s``)."""
        return self.last_publish is None or now - self.last_publish > self.resend_s

    def waited(self, now):
        """Return how long the current step has waited [s]."""
        return now - self.step_started

    def decide(self, now, step):
        """Return ADVANCE, GIVE_UP (advance without the slow drones), RESEND or WAIT."""
        if self.all_in():
            return self.ADVANCE
        if self.waited(now) > self.timeout_s(step):
            return self.GIVE_UP
        if self.resend_due(now):
            return self.RESEND
        return self.WAIT

    def give_up(self):
        """Stop waiting for the drones that let this step time out; return their ids."""
        slow = ~self.received & self.live & ~self.unresponsive
        self.unresponsive |= slow
        return np.flatnonzero(slow)


class TickMonitor:
    """Real-time pacing: the intervals between the simulator's ticks, and the missed periods.

    ``period_s`` is the tick period [s wall]; a tick later than 1.5 periods after the one
    before missed at least one period.
    """

    def __init__(self, period_s):
        self.period_s = float(period_s)
        self.last = None

    def tick(self, now):
        """Note a tick at ``now``; return ``(interval [s] or None for the first, missed)``."""
        last, self.last = self.last, now
        if last is None:
            return None, False
        interval = now - last
        return interval, interval > 1.5 * self.period_s


class CommandWait:
    """A PID node's wait for its controller's ``cmd_vel`` on a controller tick.

    A controller that was discovered and is gone (no ``cmd_vel`` publisher for ``gone_after_s``;
    a graph query can miss a live publisher for a moment) is not waited for, and neither is one
    that let a tick time out, until it sends again. Start-up (no controller seen yet, or tick 0,
    which a controller that is up may still be unable to answer) gets the longer of the two
    waits.

    Args:
        cmd_wait_timeout_s: longest wait for a tick's setpoint [s wall].
        first_tick_wait_s: longest wait at start-up [s wall].
        gone_after_s: a controller without a publisher for this long is gone [s wall].
        check_every_s: how often to ask the graph for the publisher [s wall].

    """

    WAIT, GONE, TIMED_OUT = 'wait', 'gone', 'timed out'

    def __init__(self, cmd_wait_timeout_s, first_tick_wait_s, gone_after_s=1.0,
                 check_every_s=0.2):
        self.cmd_wait_timeout_s = float(cmd_wait_timeout_s)
        self.first_tick_wait_s = float(first_tick_wait_s)
        self.gone_after_s = float(gone_after_s)
        self.check_every_s = float(check_every_s)
        self.seen = False           # a cmd_vel publisher was ever seen
        self.live = False           # one was seen within gone_after_s
        self.unresponsive = False   # the controller let a tick time out
        self.since = None           # [s] when the pending tick's wait began
        self._last_seen = None
        self._checked = None

    def check_due(self, now, waiting=True):
        """Return whether it is time to ask the graph for the ``cmd_vel`` publisher again.

        Every ``check_every_s`` while a tick is ``waiting`` for its setpoint, or while no
        controller is known to be up (not seen yet, or gone). A PID whose controller keeps
        sending asks nothing between waits: a graph query walks every endpoint of the graph,
        and a setpoint that came is proof enough (:meth:`answered`).
        """
        if not (waiting or not self.live or not self.seen):
            return False
        return self._checked is None or now - self._checked > self.check_every_s

    def publishers(self, count, now):
        """Take the graph's answer: ``count`` publishers of ``cmd_vel`` at ``now``."""
        if count > 0:
            self._last_seen = now
            self.seen = True
        self.live = self._last_seen is not None and now - self._last_seen < self.gone_after_s
        self._checked = now

    def expects(self):
        """Return whether a tick should wait for the controller (lockstep, or step 0)."""
        return not self.unresponsive and (self.live or not self.seen)

    def begin(self, now):
        """Start waiting for a tick's setpoint at ``now``."""
        self.since = now

    def answered(self, now=None):
        """Note that the controller sent a setpoint: it is waited for again.

        Given ``now``, the setpoint counts as a sighting of its publisher at ``now``.
        """
        self.unresponsive = False
        if now is not None:
            self._last_seen, self.seen, self.live = now, True, True

    def limit_s(self, tick_ns):
        """Return the wait for the setpoint of the tick at ``tick_ns`` [s]."""
        if not self.seen or tick_ns == 0:
            return max(self.cmd_wait_timeout_s, self.first_tick_wait_s)
        return self.cmd_wait_timeout_s

    def decide(self, now, tick_ns):
        """Return WAIT, GONE (answer now: the controller is gone) or TIMED_OUT (answer now).

        TIMED_OUT also marks the controller unresponsive.
        """
        if self.seen and not self.live:
            return self.GONE
        if now - self.since > self.limit_s(tick_ns):
            self.unresponsive = True
            return self.TIMED_OUT
        return self.WAIT


class SilenceWatch:
    """A watchdog on one input: silent after ``silence_s`` without it, back when it comes.

    Nothing is silent before the input first came (a node waiting for the simulator to start).
    """

    def __init__(self, silence_s):
        self.silence_s = float(silence_s)
        self.last = None      # [s] when the input last came
        self.silent = False

    def fed(self, now):
        """Note the input at ``now``; return True if it had been silent (it is back)."""
        self.last = now
        was, self.silent = self.silent, False
        return was

    def check(self, now):
        """Return the silence so far [s] if it begins at this check, else None."""
        if self.last is None or self.silent or now - self.last <= self.silence_s:
            return None
        self.silent = True
        return now - self.last

    def silent_for(self, now):
        """Return how long the input has been silent [s] (0 while it is not)."""
        return now - self.last if self.silent else 0.0


#: The roles of a drone's flight stack that announce themselves on /swarm/ready.
FLIGHT_STACK = ('relay', 'controller', 'pid')


class ReadyRoster:
    """The start-up handshake: which of ``n`` drones' ``roles`` said they are ready, and when.

    ``roles``: the roles waited for, a subset of :data:`FLIGHT_STACK`. An announcement names its
    role and drone; one that is not expected (another role, a drone id out of range) is kept
    apart in ``unexpected`` and waited for by no one. Times are the caller's [s].
    """

    def __init__(self, n, roles=FLIGHT_STACK):
        unknown = set(roles) - set(FLIGHT_STACK)
        if unknown:
            raise ValueError(f'unknown roles {sorted(unknown)}: give some of {FLIGHT_STACK}')
        self.n = int(n)
        self.roles = tuple(roles)
        self.ready_at = {}      # (role, drone) -> [s] when its announcement came
        self.setup_s = {}       # (role, drone) -> the node's own start-up time [s]
        self.unexpected = []    # (role, drone) announced but not waited for

    def announce(self, role, drone, now, setup_s=float('nan')):
        """Note that ``role`` of ``drone`` is ready at ``now``; return whether it was expected.

        A repeated announcement (a restarted node) keeps the first time.
        """
        key = (str(role), int(drone))
        if key[0] not in self.roles or not 0 <= key[1] < self.n:
            if key not in self.unexpected:
                self.unexpected.append(key)
            return False
        self.ready_at.setdefault(key, now)
        self.setup_s.setdefault(key, float(setup_s))
        return True

    def missing(self):
        """Return the (role, drone) still not ready, by drone then role."""
        return [(role, i) for i in range(self.n) for role in self.roles
                if (role, i) not in self.ready_at]

    def all_ready(self):
        """Return whether every expected node is ready."""
        return len(self.ready_at) == self.n * len(self.roles)

    def last(self, k=3):
        """Return the ``k`` latest ready nodes as ((role, drone), time), latest last."""
        return sorted(self.ready_at.items(), key=lambda item: item[1])[-k:]

    @staticmethod
    def label(role, drone):
        """Return the node name of ``role`` on ``drone`` in the bring-up's graph."""
        return f'/drone{drone}/{"noise_relay" if role == "relay" else role}'

    def describe_missing(self, limit=6):
        """Return the missing nodes as one short text, e.g. ``/drone3/controller, ...``."""
        missing = self.missing()
        names = [self.label(*key) for key in missing[:limit]]
        more = len(missing) - len(names)
        return ', '.join(names) + (f' and {more} more' if more > 0 else '')
