"""swarm_up's flight on the ROS graph: start-up, the supervisor of the steps, faults, teardown.

The graph (one process per node or composed) comes from :func:`swarm_sim.tools.bringup.plan_graph`;
the command line from :mod:`swarm_sim.tools.swarm_up_cli`.
"""

import json
import math
import os
from pathlib import Path
import signal
import sys
import time

import numpy as np

from swarm_sim.core.arrays import check_ids, MessageError
from swarm_sim.core.lockstep import ReadyRoster
from swarm_sim.core.mission import mission_time_limit
from swarm_sim.core.reward import EpisodeMetrics
from swarm_sim.core.world import world_arrays
from swarm_sim.ros.codec import read_swarm_state, stamp_to_seconds
from swarm_sim.ros.lifecycle import make_executor, Teardown
from swarm_sim.tools.bringup import (
    ComposedGraph,
    discovery_environment,
    ProcessGraph,
)
from swarm_sim.tools.swarm_up_cli import (
    _plan,
    Progress,
    report,
    startup_limit_s,
    UsageError,
)
from swarm_sim.tools.swarm_up_results import _ros_results, Outcome


#: After the simulator's death, the other nodes are stopped once each reported the silence on
#: /diagnostics (WARN: a node notices 0.75 s of silence, reports within its next 1 s period),
#: or after this many wall seconds at most (a starved or dead node never reports).
SIM_DEATH_GRACE_S = 6.0


class Supervisor:
    """The bring-up's own node: records every state, counts events, knows when it is over."""

    def __init__(self, node, scenario, reward, length_s=None):
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock

        from swarm_msgs.msg import NodeReady, SwarmEvent, SwarmState, World
        from swarm_sim.ros import qos

        self.node = node
        self.scenario = scenario
        world = world_arrays(scenario)
        self.world = world
        self.metrics = EpisodeMetrics(reward, range(scenario.n_drones), world.goal,
                                      scenario.goal_tolerance, world.obstacle_centres,
                                      world.obstacle_radii)
        self.score_every = max(1, round(scenario.pid_hz / reward.reward_hz))
        # The longest the episode may run [steps]: the episode length, a mission's limit, or
        # none (until stopped); it ends at the simulator's EPISODE_END (end_step).
        length = scenario.duration_s if length_s is None else length_s
        self.max_step = round(length * scenario.pid_hz) if math.isfinite(length) else None
        self.end_step = self.max_step
        n = scenario.n_drones
        rows = 1 + (self.max_step if self.max_step is not None else 60 * scenario.pid_hz)
        self.position = np.full((rows, n, 3), np.nan)
        self.velocity = np.full((rows, n, 3), np.nan)
        self.legs = []   # the mission's leg results, from LEG_END events
        self.last_step = -1
        self.clock_s = 0.0   # the simulator's newest /clock [s]
        self.taken = 0       # messages taken so far, of every topic (see _drain)
        self.heard_simulator = False   # its latched /swarm/world arrived
        self.late_inputs = 0
        self.late_per_drone = [0] * scenario.n_drones
        self.rejected = 0   # states and events that did not decode or name unknown drones
        self.ended = False
        self.first_state_wall = None    # wall time [s, monotonic] of step 0's state
        self.flight_wall = None         # ... of step 1's: step 0 is the start handshake
        self.events = SwarmEvent
        self.flags = SwarmState
        # Steps each drone flew on its PID's failsafe, on a late setpoint, with stopped rotors
        # (the states' flags: sim time, so a lockstep run counts the same whatever the load),
        # and its first step on the failsafe or with stopped rotors (a late setpoint is normal
        # in real time: a controller tick that came a PID period late).
        self.failsafe_steps = np.zeros(n, dtype=np.int64)
        self.late_setpoint_steps = np.zeros(n, dtype=np.int64)
        self.stopped_steps = np.zeros(n, dtype=np.int64)
        self.first_uncontrolled = np.full(n, -1, dtype=np.int64)
        # The flight stacks' start-up announcements, on this process's clock.
        self.roster = ReadyRoster(n)
        node.create_subscription(NodeReady, '/swarm/ready', self._on_ready, qos.READY_READER)
        node.create_subscription(SwarmState, '/swarm/states', self._on_states,
                                 qos.recording_qos(scenario.clock), raw=True)   # NumPy decoding
        node.create_subscription(SwarmEvent, '/swarm/events', self._on_event, qos.EVENTS)
        # Every node's counters (rejected messages, late answers, ...), latest per node.
        self.diagnostics = {}
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 qos.EVENTS)
        node.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK)
        node.create_subscription(World, '/swarm/world', self._on_world, qos.LATCHED_READER)

    def _on_world(self, msg):
        from swarm_sim.ros.codec import read_world

        self.taken += 1
        self.heard_simulator = True
        try:
            world = read_world(msg)
        except MessageError:
            self.rejected += 1
            return
        if world.version:   # a command changed the goal or the obstacles
            self.metrics.retarget(world)

    def _on_ready(self, msg):
        self.taken += 1
        self.roster.announce(msg.role, msg.drone_id, time.monotonic(), msg.setup_s)

    def _on_clock(self, msg):
        self.taken += 1
        self.clock_s = stamp_to_seconds(msg.clock)

    @property
    def sim_time_s(self):
        """The simulator's sim time now, as far as this node knows [s].

        The newest /clock: the recorded states can lag it by hundreds of steps, for this reader
        is no part of the lockstep handshake.
        """
        return max(self.clock_s, self.last_step / self.scenario.pid_hz)

    def _on_diagnostics(self, msg):
        self.taken += 1
        for status in msg.status:
            values = {}
            for kv in status.values:
                try:
                    values[kv.key] = int(kv.value)
                except ValueError:
                    values[kv.key] = kv.value
            self.diagnostics[status.name] = {'level': ord(status.level),   # byte field
                                             'message': status.message, **values}

    def _on_states(self, data):
        self.taken += 1
        try:
            state = read_swarm_state(data)
            if state.step <= self.last_step or (self.max_step is not None
                                                and state.step > self.max_step):
                return
            check_ids(state, self.scenario.n_drones)
        except MessageError:
            self.rejected += 1
            return
        if self.first_state_wall is None:
            self.first_state_wall = time.monotonic()
        if self.flight_wall is None and state.step >= 1:
            self.flight_wall = time.monotonic()
        order = np.argsort(state.ids)
        k = state.step
        if k >= len(self.position):   # an open-ended run: grow the recording
            grow = np.full_like(self.position, np.nan)
            self.position = np.concatenate([self.position, grow])
            self.velocity = np.concatenate([self.velocity, grow.copy()])
        self.position[k] = state.position[order]
        self.velocity[k] = state.velocity[order]
        flags = state.flags[order]
        failsafe = (flags & self.flags.FLAG_FAILSAFE) > 0
        late = (flags & self.flags.FLAG_LATE_SETPOINT) > 0
        stopped = (flags & self.flags.FLAG_ALIVE) == 0
        self.failsafe_steps += failsafe
        self.late_setpoint_steps += late
        self.stopped_steps += stopped
        self.first_uncontrolled[(self.first_uncontrolled < 0) & (failsafe | stopped)] = k
        self.last_step = k
        self.metrics.add_state(state.time, state.position[order],
                               score=k % self.score_every == 0)

    def _on_event(self, msg):
        self.taken += 1
        kinds = self.events
        if msg.kind in (kinds.COLLISION_DRONE_DRONE, kinds.COLLISION_DRONE_OBSTACLE,
                        kinds.COLLISION_GROUND):
            other = msg.other_id if msg.kind == kinds.COLLISION_DRONE_DRONE else None
            if not self.metrics.add_collision(stamp_to_seconds(msg.header.stamp), msg.drone_id,
                                              other):
                self.rejected += 1   # names drones the episode does not have
        elif msg.kind == kinds.LATE_INPUT:
            self.late_inputs += 1
            if 0 <= msg.drone_id < len(self.late_per_drone):
                self.late_per_drone[msg.drone_id] += 1
        elif msg.kind == kinds.EPISODE_END:
            self.ended = True
            self.end_step = int(msg.step)
        elif msg.kind == kinds.LEG_END:
            try:
                self.legs.append(json.loads(msg.detail))
            except ValueError:
                self.rejected += 1

    @property
    def done(self):
        """True once the episode ended and its last state was recorded."""
        return self.ended and self.last_step >= self.end_step


def _drain(executor, taken, budget_s=1.0):
    """Run the callbacks of what already arrived (for at most ``budget_s`` of wall time).

    ``taken()`` counts the messages the process took so far. A bring-up starved of CPU finds a
    backlog when it runs again: a death is dated after it, else by the state of seconds ago
    (CI saw a kill at 3 s of sim time dated 0.0 s).
    """
    deadline = time.monotonic() + budget_s
    while time.monotonic() < deadline:
        before = taken()
        executor.spin_once(timeout_sec=0.0)
        if taken() == before:
            return


class _Interrupted:
    """SIGINT and SIGTERM, caught as a flag that the flight loop checks.

    Never raised inside a callback; installed even where the shell ignores SIGINT (a
    background job). True once a signal came.
    """

    def __init__(self):
        self.signal = None
        self.count = 0   # signals so far
        self._previous = {sig: signal.signal(sig, self._on_signal)
                          for sig in (signal.SIGINT, signal.SIGTERM)}

    def _on_signal(self, signum, frame):
        self.signal = signum
        self.count += 1

    def since(self, count):
        """Return a callable: whether a signal came after the first ``count`` ones."""
        return lambda: self.count > count

    def __bool__(self):
        return self.signal is not None

    def restore(self):
        """Put the handlers back that were there before."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _wait_until_silence_reported(executor, supervisor, labels, grace_s=SIM_DEATH_GRACE_S):
    """Spin until every node of ``labels`` reports WARN on /diagnostics, or ``grace_s`` passed."""
    from diagnostic_msgs.msg import DiagnosticStatus

    warn = ord(DiagnosticStatus.WARN)
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline and any(
            supervisor.diagnostics.get(label, {}).get('level') != warn for label in labels):
        executor.spin_once(timeout_sec=0.05)


def run_ros(args, scenario_file, scenario, model, reward):
    """Fly the episode through the ROS graph, write the run folder, tear down; return the status.

    Results first: the run folder (summary, states, plot, video) is written, atomically, as
    soon as the flight ended, however it ended (the episode's end, the simulator's death, a
    timeout, Ctrl-C or SIGTERM: ``completed: false`` and the ``failure``), before any step of
    the teardown, which can block. Each teardown step (the graph, the recorder, the live
    server, the node, rclpy) then has a deadline (:class:`swarm_sim.ros.lifecycle.Teardown`):
    past it swarm_up says which step blocked and exits anyway, after it killed every process it
    started; a signal during the teardown cuts every deadline to 1 s.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    specs = _plan(args, scenario_file, scenario, model)
    nodes = sum(len(getattr(spec, 'members', (spec,))) for spec in specs)
    if args.per_drone:
        from swarm_sim.tools.drone_stack import StackSpec, write_stack

        for spec in specs:
            if isinstance(spec, StackSpec):
                write_stack(spec)
    if not args.compose:
        # Before this process's own participant: it and every node process discover alike.
        env, note = discovery_environment(len(specs) + 1, Path(args.output) / 'logs')
        os.environ.update(env)
        if note:
            print(note, file=sys.stderr)
    # Ctrl-C and SIGTERM end the flight as a KeyboardInterrupt in this loop, not through
    # rclpy's handler: that shuts the context down under a spinning executor, which then
    # raises ExternalShutdownException or, inside its wait, a bare RuntimeError.
    rclpy.init(args=['swarm_up'], signal_handler_options=SignalHandlerOptions.NO)
    interrupted = _Interrupted()
    node = rclpy.create_node('swarm_up')
    executor = make_executor(args.executor)
    executor.add_node(node)
    length = math.inf if args.until_stopped else (
        mission_time_limit(args.legs) if args.legs else None)
    supervisor = Supervisor(node, scenario, reward, length)
    recorder = None
    if args.record:
        from swarm_sim.ros.recorder import McapRecorder

        recorder = McapRecorder(node, Path(args.output) / 'recording')
    live = None
    if args.foxglove is not None:
        from swarm_sim.ros.live import LiveServer

        try:
            live = LiveServer(node, args.foxglove)
        except OSError as error:
            if recorder is not None:
                recorder.abort()
            node.destroy_node()
            rclpy.try_shutdown()
            interrupted.restore()
            raise UsageError(str(error)) from None
    os.environ['SWARM_EXECUTOR'] = args.executor   # the executor of every node process too
    if args.compose:
        graph = ComposedGraph(specs, executor)
    else:
        graph = ProcessGraph(specs, Path(args.output) / 'logs', args.prefixes)
    deaths, restarts, failure, crash = [], [], None, None
    progress = Progress(scenario, quiet=args.quiet, length_s=length)
    started = time.monotonic()
    startup_limit = startup_limit_s(args, scenario)

    def heard_yet():   # spins the bring-up's node a moment: has the simulator been heard?
        executor.spin_once(timeout_sec=0.05)
        if interrupted:
            raise KeyboardInterrupt
        return supervisor.heard_simulator

    try:
        try:
            graph.start() if args.compose else graph.start(heard_yet)
        except TimeoutError as error:
            failure = f'{error}; see its log in {Path(args.output) / "logs"}'
        if live is not None:
            progress.log(f'live: open Foxglove and connect to {live.url}', always=True)
        progress.log(f'{nodes} nodes {"composed in one process" if args.compose else "in "}'
                     f'{"" if args.compose else f"{len(specs)} processes"}; '
                     f'{scenario.n_drones} drones, {args.episode.controller} ({model}), '
                     f'{scenario.clock}, noise {args.episode.noise.position_sigma:g}')
        last_check = 0.0
        while failure is None and not supervisor.done:
            executor.spin_once(timeout_sec=0.05)
            if interrupted:
                raise KeyboardInterrupt
            now = time.monotonic()
            if now - last_check < 0.2:
                continue   # keep the loop on the messages; look at the processes at 5 Hz
            last_check = now
            for spec, code in graph.deaths():
                _drain(executor, lambda: supervisor.taken + (recorder.count if recorder else 0))
                deaths.append({'node': spec.label, 'exit_code': code,
                               'sim_time_s': supervisor.sim_time_s})
                progress.log(f'warning: node {spec.label} died (exit code {code}) at sim time '
                             f'{deaths[-1]["sim_time_s"]:.2f} s'
                             + ('' if spec.drone_id is None else
                                f'; drone {spec.drone_id} is on its failsafe, the others fly on'))
                if spec.is_simulator:
                    failure = f'the simulator ({spec.label}) died; see its log in ' \
                              f'{Path(args.output) / "logs"}'
                elif spec.drone_id is not None and \
                        graph.restarts.get(spec, 0) < args.respawn:
                    graph.restart(spec)
                    restarts.append({'node': spec.label,
                                     'sim_time_s': deaths[-1]['sim_time_s']})
                    progress.log(f'restarted {spec.label} (restart '
                                 f'{graph.restarts[spec]} of at most {args.respawn})',
                                 always=True)
                elif supervisor.first_state_wall is None and failure is None:
                    # Before step 0 its drone cannot become ready: waiting out the start-up
                    # limit would only hide the cause.
                    failure = (f'node {spec.label} died during start-up (exit code {code}), '
                               f'before step 0; nothing flew; see its log in '
                               f'{Path(args.output) / "logs"}')
            if failure:
                if supervisor.first_state_wall is not None:
                    # Let the nodes notice the silence themselves, as they would on drones with
                    # no supervisor; then stop them.
                    dead = {d['node'] for d in deaths}
                    _wait_until_silence_reported(
                        executor, supervisor,
                        [s.label for s in specs if not s.is_simulator and s.label not in dead])
                break
            if supervisor.first_state_wall is None and now - started > startup_limit:
                failure = (f'not ready within {startup_limit:g} s (--startup-timeout): '
                           f'{supervisor.roster.describe_missing()}; nothing flew; see their '
                           f'logs in {Path(args.output) / "logs"}')
                break
            if now - started > args.timeout:
                failure = f'the episode did not end within --timeout {args.timeout:g} s'
                break
            progress.update(supervisor)
    except (KeyboardInterrupt, ExternalShutdownException):
        failure = ('interrupted (SIGTERM)' if interrupted.signal == signal.SIGTERM else
                   'interrupted (Ctrl-C)')
    except Exception as error:   # a bug: the flight so far is still written, then re-raised
        crash = error
        failure = f'swarm_up failed: {error!r}'
    ended = time.monotonic()
    if args.until_stopped and crash is None and failure is not None and \
            failure.startswith('interrupted'):
        failure = None   # Ctrl-C (or SIGTERM) is how an open-ended run ends
        progress.log('stopped: writing the run folder', always=True)
    progress.close()
    status = 1
    teardown = Teardown(urgent=interrupted.since(interrupted.count))
    try:
        outcome = Outcome(started, ended, startup_limit, deaths, restarts, failure)
        results = _ros_results(args, scenario, model, supervisor, outcome)
        status = report(args, scenario, model, *results, results[0]['failure'])
    finally:   # whatever happened above: no process of the graph is left behind
        # The graph's stop (15 s), then four steps: past them, the kernel ends this process.
        teardown.arm_backstop(15.0 + 4 * teardown.deadline_s + 10.0)
        # ProcessGraph.stop: SIGINT, 5 s, SIGTERM, 2 s, SIGKILL, 2 s; then kill what is left.
        if not teardown.run('graph stop', graph.stop, deadline_s=15.0) and \
                hasattr(graph, 'kill_all'):
            graph.kill_all()
        if recorder is not None:
            teardown.run('recorder close', recorder.close)
        if live is not None:
            teardown.run('live server close', live.close)
        teardown.run('node destruction', node.destroy_node)
        teardown.run('rclpy shutdown', rclpy.try_shutdown)
        interrupted.restore()
    if crash is not None:
        if teardown.blocked:
            import traceback

            traceback.print_exception(crash)
            teardown.exit(1)
        raise crash
    return teardown.exit(status)
