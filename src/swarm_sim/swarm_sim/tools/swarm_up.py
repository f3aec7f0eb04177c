"""``ros2 run swarm_sim swarm_up``: bring up the whole swarm for a scenario, fly one episode.

Starts the simulator, the metrics node and, per drone, a noise relay, a controller and a PID,
either one process per node (as on real drones) or composed in this process (``--compose``);
shows live progress; ends at the episode's end, on Ctrl-C, or when the simulator dies; always
stops every process it started; and writes the run folder (summary.json, states.npz,
trajectory.png, and with ``--record`` a rosbag2 bag of every topic, recording/). ``--transport
inproc`` flies the same episode with the same cores and no ROS.
"""

import argparse
from dataclasses import asdict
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
from swarm_sim.core.perception import MOTIONS
from swarm_sim.core.resources import reward_config_path, scenario_path
from swarm_sim.core.reward import EpisodeMetrics, RewardParams
from swarm_sim.core.scenario import load_scenario, MAX_DRONES
from swarm_sim.core.world import world_arrays
from swarm_sim.ros.codec import read_swarm_state, stamp_to_seconds
from swarm_sim.ros.lifecycle import make_executor, Teardown
from swarm_sim.ros.live import DEFAULT_PORT
from swarm_sim.tools.bringup import (
    check_params_file,
    ComposedGraph,
    CONTROLLERS,
    discovery_environment,
    parse_prefix,
    plan_graph,
    ProcessGraph,
    resolve_model,
)
from swarm_sim.tools.plugins import policy_factory
from swarm_sim.tools.run_output import _atomic_write, prepare_output_dir, write_run_folder


#: After the simulator's death, the other nodes are stopped once each reported the silence on
#: /diagnostics (WARN: a node notices 0.75 s of silence, reports within its next 1 s period),
#: or after this many wall seconds at most (a starved or dead node never reports).
SIM_DEATH_GRACE_S = 6.0


#: One process per node starts at most this many node processes per CPU core unless
#: ``--startup-timeout`` is given. Measured on 2 cores (benchmarks/startup.json, 2026-12-22):
#: N = 20 (62 processes, 31 per core) was ready in 58-65 s, N = 50 (152) was not within 180 s.
PROCESSES_PER_CORE = 32


class UsageError(Exception):
    """Bad command line or configuration: one line for the user, exit status 2."""


def build_parser():
    """Return the command-line parser of swarm_up."""
    parser = argparse.ArgumentParser(
        prog='ros2 run swarm_sim swarm_up',
        description='Bring up the whole swarm graph for a scenario (simulator, metrics, and per '
                    'drone a noise relay, a controller and a PID), fly one episode and write the '
                    'run folder (summary.json, states.npz, trajectory.png, logs/).',
        epilog='example: ros2 run swarm_sim swarm_up --drones 5 --controller gnn --model '
               'gnn_noise --noise 0.2 --output results/run',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--spec', metavar='FILE', default=None,
                        help="episode spec YAML (swarm_sim.core.spec; a run folder's spec.yaml "
                             'flies that run again); the flags below that are given win over '
                             'it')
    parser.add_argument('--scenario', default=None,
                        help='scenario YAML: a path, or the name of an installed one '
                             '(default: deployment)')
    parser.add_argument('--output', default='results/run', help='run folder to write')
    parser.add_argument('--drones', type=int, default=None,
                        help=f"number of drones (1..{MAX_DRONES}); 0 keeps the scenario's "
                             '(default)')
    parser.add_argument('--controller', choices=sorted(CONTROLLERS), default=None,
                        help='controller on every drone (default: gnn)')
    parser.add_argument('--model', default=None,
                        help='GNN checkpoint (name or path; default gnn_general_fast, and '
                             'gnn_robust, the model trained for noise, with --noise) or Boids '
                             'preset (default: default)')
    parser.add_argument('--noise', type=float, default=None,
                        help='Gaussian sigma on what each drone perceives of the others, the '
                             'goal and the obstacles [m, m/s]; the controllers then filter at '
                             'that sigma and the GNN flies the model trained for noise, unless '
                             '--filter-sigma and --model say otherwise (default: 0)')
    parser.add_argument('--filter-sigma', type=float, default=None, metavar='SIGMA',
                        help='Kalman-filter what each controller perceives, assuming this noise '
                             'sigma (swarm_sim.core.perception); default the --noise value; '
                             '0: no filter')
    parser.add_argument('--filter-motion', choices=MOTIONS, default=None,
                        help="the filter's model of the other drones' motion: cv, one "
                             'constant-velocity Kalman filter (default); imm, an interacting '
                             'multiple model filter (manoeuvring, steady or hovering) whose '
                             'uncertainty follows the motion, so hovering neighbours are known '
                             'closer')
    parser.add_argument('--shield', action=argparse.BooleanOptionalAction, default=None,
                        help="check every controller's command with the safety shield "
                             '(swarm_sim.core.safety): keep a margin from the perceived drones '
                             'and '
                             'obstacles that grows with the uncertainty of --filter-sigma; '
                             "default: the controller package's (on for the GNN, as "
                             'gnn_general_fast was benchmarked; off for the Boids expert)')
    parser.add_argument('--dropout', type=float, default=None,
                        help="probability that a relay does not refresh a drone's observation "
                             '(it keeps the last one, as a lossy radio would; default: 0)')
    parser.add_argument('--seed', type=int, default=None, help="seed; default the scenario's")
    parser.add_argument('--duration', type=float, default=None,
                        help="episode length [s sim time]; default the scenario's")
    parser.add_argument('--clock', choices=('lockstep', 'realtime'), default=None,
                        help="clock mode; default the scenario's")
    parser.add_argument('--transport', choices=('ros', 'inproc'), default=None,
                        help='ros: the ROS 2 graph (default); inproc: the same cores without '
                             'ROS')
    parser.add_argument('--compose', action='store_true',
                        help='compose every node in this process instead of a process per node')
    parser.add_argument('--record', action='store_true',
                        help='record every topic as a rosbag2 bag (MCAP storage) in the run '
                             "folder's recording/ (with the markers of --markers)")
    parser.add_argument('--markers', action='store_true',
                        help='publish /swarm/markers (visualization_msgs/MarkerArray, for RViz '
                             "and Foxglove): drones, trails, goal, obstacles, and drone 0's "
                             'perceived neighbours with their shield margins; on with --record '
                             'and --foxglove')
    parser.add_argument('--foxglove', type=int, nargs='?', const=DEFAULT_PORT, default=None,
                        metavar='PORT',
                        help='serve every topic live over the Foxglove WebSocket protocol on '
                             f'ws://localhost:PORT (default port {DEFAULT_PORT}); open Foxglove '
                             'and connect to it (with --clock realtime to watch at 1x)')
    parser.add_argument('--video', action='store_true',
                        help='write an animated top-down view of the flight to flight.gif in '
                             'the run folder')
    parser.add_argument('--timeout', type=float, default=600.0,
                        help='give up when the episode has not ended after this long [s wall]')
    parser.add_argument('--startup-timeout', type=float, default=None, metavar='S',
                        help="fail, before step 0, when not every drone's relay, controller and "
                             'PID is ready after this long [s wall]; default 30 s + 3 s per '
                             'drone')
    parser.add_argument('--executor', choices=('events', 'single'), default='events',
                        help="this process's executor: rclpy's EventsExecutor or the "
                             'SingleThreadedExecutor')
    parser.add_argument('--respawn', type=int, default=0, metavar='K',
                        help='restart a per-drone node (relay, controller, PID) that dies, up '
                             "to K times each, as a launch file's respawn would; 0: never")
    parser.add_argument('--prefix', action='append', default=[], metavar='GLOB=COMMAND',
                        help="process per node: start the nodes whose name matches GLOB under "
                             "COMMAND, e.g. '/drone[01]/*=ip netns exec host1' or "
                             "'/sim=taskset -c 0'; repeatable, the first match wins")
    parser.add_argument('--params-file', metavar='FILE',
                        help='ROS parameters file (/NODE: ros__parameters: layout, wildcards '
                             'such as /**/pid; see config/params/) passed to every node; what '
                             'the bring-up sets itself (scenario, drone count, clock, seed, '
                             'rates, noise, model, filter, shield) wins over the file')
    parser.add_argument('--quiet', action='store_true', help='no live progress')
    parser.add_argument('--dry-run', action='store_true',
                        help='check the arguments, the scenario, the model and the installed '
                             'nodes, print the graph that would fly (a command line per node), '
                             'and exit: start nothing, write nothing')
    return parser


def _check_flags(args):
    """Raise UsageError, naming the flag, for a flag given with a value out of range."""
    if args.drones is not None and not 0 <= args.drones <= MAX_DRONES:
        raise UsageError(f'--drones {args.drones}: give a count between 1 and {MAX_DRONES} '
                         '(0 keeps the scenario)')
    if args.noise is not None and (not math.isfinite(args.noise) or args.noise < 0):
        raise UsageError(f'--noise {args.noise}: a sigma must be a finite number >= 0')
    if args.filter_sigma is not None and (not math.isfinite(args.filter_sigma)
                                          or args.filter_sigma < 0):
        raise UsageError(f'--filter-sigma {args.filter_sigma}: a sigma must be a finite number '
                         '>= 0 (0: no filter)')
    if args.dropout is not None and not 0.0 <= args.dropout <= 1.0:
        raise UsageError(f'--dropout {args.dropout}: give a probability between 0 and 1')
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f'--duration {args.duration}: give a positive number of seconds')
    if args.seed is not None and args.seed < 0:
        raise UsageError(f'--seed {args.seed}: give a seed >= 0')


def episode_from_args(args):
    """Return the EpisodeSpec of the command line: ``--spec FILE`` under the flags given.

    Without ``--spec`` the spec's defaults are under them. ``--noise S`` also sets the filter
    to S (a calibrated sensor) unless ``--filter-sigma`` is given; without a spec file the
    shield is the controller package's default (``shield`` in its declaration).
    """
    from dataclasses import replace

    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.spec import EpisodeSpec, load_spec

    _check_flags(args)
    try:
        base = EpisodeSpec() if args.spec is None else load_spec(args.spec)
    except ValueError as error:
        raise UsageError(f'--spec {error}') from None
    changes = {key: getattr(args, flag) for flag, key in (
        ('scenario', 'scenario'), ('drones', 'n_drones'), ('seed', 'seed'),
        ('duration', 'duration_s'), ('clock', 'clock'), ('controller', 'controller'),
        ('model', 'model'), ('transport', 'transport')) if getattr(args, flag) is not None}
    noise, perception, safety = base.noise, base.perception, base.safety
    if args.noise is not None:
        noise = replace(noise, position_sigma=args.noise, velocity_sigma=args.noise,
                        goal_sigma=args.noise, obstacle_sigma=args.noise)
    if args.dropout is not None:
        noise = replace(noise, dropout=args.dropout)
    if args.filter_sigma is not None:
        perception = replace(perception, filter_sigma=args.filter_sigma)
    elif args.noise is not None:   # a calibrated sensor: the filter assumes the noise injected
        perception = replace(perception, filter_sigma=args.noise)
    if args.filter_motion is not None:
        perception = replace(perception, filter_motion=args.filter_motion)
    controller = changes.get('controller', base.controller)
    if controller not in CONTROLLERS:   # a spec file may name any controller
        raise UsageError(f"--spec {args.spec}: controller {controller!r} is not installed "
                         f"(installed: {', '.join(sorted(CONTROLLERS))})")
    if args.shield is not None:
        safety = (safety or SafetyParams()) if args.shield else None
    elif args.spec is None:
        safety = SafetyParams() if CONTROLLERS[controller].shield else None
    try:
        return replace(base, noise=noise, perception=perception, safety=safety, **changes)
    except ValueError as error:
        raise UsageError(str(error)) from None


def _check_args(args):
    """Check the command line and load what it names; return (path, scenario, policy).

    Sets ``args.episode``, the run's EpisodeSpec with its model resolved.
    """
    from swarm_sim.core.spec import dump_spec

    episode = resolve_model(episode_from_args(args))
    args.episode = episode
    if args.respawn < 0:
        raise UsageError(f'--respawn {args.respawn}: give a count >= 0')
    if args.prefix and (args.compose or episode.transport == 'inproc'):
        raise UsageError('--prefix applies to one process per node: drop --compose and '
                         '--transport inproc')
    try:
        args.prefixes = [parse_prefix(text) for text in args.prefix]
    except ValueError as error:
        raise UsageError(str(error)) from None
    if args.startup_timeout is not None and not args.startup_timeout > 0:
        raise UsageError(f'--startup-timeout {args.startup_timeout}: give a positive number of '
                         'seconds')
    for flag, given in (('--record', args.record), ('--markers', args.markers),
                        ('--foxglove', args.foxglove is not None)):
        if given and episode.transport == 'inproc':
            raise UsageError(f'{flag} needs --transport ros (there are no topics in-process)')
    if args.foxglove is not None and not 1 <= args.foxglove <= 65535:
        raise UsageError(f'--foxglove {args.foxglove}: give a TCP port between 1 and 65535')
    args.markers = args.markers or args.record or args.foxglove is not None
    if args.record:   # before anything starts or is written: the run folder included
        from swarm_sim.ros.recorder import check_schemas, SchemaError

        try:
            check_schemas()
        except SchemaError as error:
            raise UsageError(f'--record: {error}') from None
    try:
        path = scenario_path(episode.scenario)
        scenario = load_scenario(path, episode.scenario_overrides())
    except (FileNotFoundError, ValueError) as error:
        raise UsageError(str(error)) from None
    cores = len(os.sched_getaffinity(0))
    processes = 3 * scenario.n_drones + 2
    if episode.transport == 'ros' and not args.compose and args.startup_timeout is None and \
            processes > PROCESSES_PER_CORE * cores:
        raise UsageError(
            f'{scenario.n_drones} drones as one process per node start {processes} processes '
            f'on {cores} cores, over {PROCESSES_PER_CORE} a core: on 2 cores 20 drones took '
            'about a minute to be ready and 50 were not within 3 minutes '
            '(benchmarks/startup.json); fly them with --compose (50 drones ready in 7 s), or '
            'give --startup-timeout S to try anyway')
    if args.params_file is not None:
        if episode.transport == 'inproc':
            raise UsageError('--params-file applies to the ROS graph: drop --transport inproc')
        try:
            check_params_file(args.params_file, scenario, episode.controller, args.markers)
        except ValueError as error:
            raise UsageError(f'--params-file: {error}') from None
    model = episode.model
    try:
        policy = policy_factory(episode.controller)(model)
    except Exception as error:  # noqa: BLE001 - each policy has its own error types
        raise UsageError(f'--model {model}: {error}') from None
    if not args.dry_run:
        try:
            prepare_output_dir(args.output)
            _atomic_write(Path(args.output) / 'spec.yaml',
                          lambda tmp: Path(tmp).write_text(dump_spec(episode), encoding='utf-8'))
        except OSError as error:
            raise UsageError(str(error)) from None
    return path, scenario, model, policy


def startup_limit_s(args, scenario):
    """Return how long the flight stacks may take to be ready [s wall] (``--startup-timeout``)."""
    if args.startup_timeout is not None:
        return args.startup_timeout
    return 30.0 + 3.0 * scenario.n_drones


def _plan(args, scenario_file, scenario, model):
    """Return the NodeSpecs of the graph this command line flies."""
    return plan_graph(scenario_file, scenario, args.episode, recording=args.record,
                      markers=args.markers, params_file=args.params_file,
                      startup_timeout_s=startup_limit_s(args, scenario) + 30.0)


def dry_run(args, scenario_file, scenario, model):
    """Print what the run would start, a line per node; raise UsageError if one is missing."""
    import shlex

    episode = args.episode
    shield = 'shielded' if episode.shielded else 'unshielded'
    print(f'{scenario.name}: {scenario.n_drones} drones, {scenario.duration_s:g} s '
          f'{scenario.clock}, {episode.controller} ({model}, {shield}), noise '
          f'{episode.noise.position_sigma:g}, filter sigma '
          f'{episode.perception.filter_sigma:g} ({episode.perception.filter_motion}); run '
          f'folder {args.output}')
    if episode.transport == 'inproc':
        print('inproc: every drone in this process, no ROS graph')
        return
    specs = _plan(args, scenario_file, scenario, model)
    graph = ProcessGraph(specs, Path(args.output) / 'logs', args.prefixes)
    for spec in specs:
        try:   # graph.command resolves the executable as ros2 run does
            line = graph.command(spec)
        except FileNotFoundError as error:
            raise UsageError(f'{spec.label}: {error}') from None
        print(f'composed: {spec.label} ({spec.package} {spec.executable})' if args.compose
              else shlex.join(line))


def _summary_base(args, scenario, model, transport):
    episode = args.episode
    return {
        'n_drones': scenario.n_drones, 'controller': episode.controller, 'model': model,
        'seed': scenario.seed, 'clock': scenario.clock, 'transport': transport,
        'composed': bool(args.compose) if transport == 'ros' else None,
        'noise': asdict(episode.noise), 'filter_sigma': episode.perception.filter_sigma,
        'filter_motion': episode.perception.filter_motion,
        'shield': episode.shielded,
        'scenario': scenario.name,
    }


def _flight_rate(supervisor, ended, pid_hz):
    """Sim seconds per wall second from step 1 on.

    Step 0 waits for every drone to answer it (DDS discovery: 0.1-3 s), in both clock modes;
    that wait says nothing about how fast the graph flies, so it is part of ``start_wait_s``.
    """
    if supervisor.flight_wall is None or supervisor.last_step < 2:
        return 0.0
    flown = (supervisor.last_step - 1) / pid_hz
    return flown / max(ended - supervisor.flight_wall, 1e-9)


def run_inproc(args, scenario, model, policy, reward):
    """Fly the episode with the in-process runner; return (summary, t, position, velocity)."""
    from swarm_sim.core.episode import fly

    result = fly(scenario, policy, args.episode, reward=reward)
    sim_time = float(result.t[-1])
    summary = {**_summary_base(args, scenario, model, 'inproc'), **result.metrics,
               'sim_time_s': sim_time, 'wall_time_s': result.wall_time_s,
               'real_time_factor': sim_time / max(result.wall_time_s, 1e-9),
               'start_wait_s': 0.0, 'startup': None,
               'failsafe_s_per_drone': [0.0] * scenario.n_drones,
               'late_setpoint_s_per_drone': [0.0] * scenario.n_drones,
               'rotors_stopped_s_per_drone': [0.0] * scenario.n_drones,
               'first_uncontrolled_s_per_drone': [None] * scenario.n_drones,
               'late_inputs': 0,
               'late_inputs_per_drone': [0] * scenario.n_drones,
               'node_deaths': [], 'node_restarts': [], 'rejected_messages': 0,
               'diagnostics': {}, 'contacts': result.contact_log,
               'missing_states': 0, 'completed': True, 'failure': None}
    return summary, result.t, result.position, result.velocity


class Supervisor:
    """The bring-up's own node: records every state, counts events, knows when it is over."""

    def __init__(self, node, scenario, reward):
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
        self.max_step = round(scenario.duration_s * scenario.pid_hz)
        n = scenario.n_drones
        self.position = np.full((self.max_step + 1, n, 3), np.nan)
        self.velocity = np.full((self.max_step + 1, n, 3), np.nan)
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
        self.taken += 1
        self.heard_simulator = True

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
            if state.step <= self.last_step or state.step > self.max_step:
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

    @property
    def done(self):
        """True once the episode ended and its last state was recorded."""
        return self.ended and self.last_step >= self.max_step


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
    supervisor = Supervisor(node, scenario, reward)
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
    progress = _Progress(scenario, quiet=args.quiet)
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
        progress.log(f'{len(specs)} nodes {"composed in one process" if args.compose else "in "}'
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
    progress.close()
    status = 1
    teardown = Teardown(urgent=interrupted.since(interrupted.count))
    try:
        results = _ros_results(args, scenario, model, supervisor, deaths, restarts, failure,
                               started, ended, startup_limit)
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


def _startup(supervisor, started, limit_s):
    """Return the start-up part of the summary: when the flight stacks were ready, who last."""
    roster = supervisor.roster
    ready_s = (max(roster.ready_at.values()) - started) if roster.all_ready() else None
    if ready_s is not None and supervisor.first_state_wall is not None:
        # The simulator heard the last announcement before this process did.
        ready_s = min(ready_s, supervisor.first_state_wall - started)
    setup = {}
    for (role, _), seconds in roster.setup_s.items():
        setup.setdefault(role, []).append(seconds)
    return {
        'limit_s': limit_s,
        'ready_s': ready_s,   # from the bring-up's start to the last node's announcement
        'step0_s': (supervisor.flight_wall - supervisor.first_state_wall
                    if supervisor.flight_wall else None),   # step 0's answer (the handshake)
        'last_ready': [{'node': ReadyRoster.label(*key), 'ready_s': t - started}
                       for key, t in roster.last(3)],
        'not_ready': [ReadyRoster.label(*key) for key in roster.missing()],
        # each role's slowest process: from its start to ready (imports, model, discovery)
        'setup_s_max': {role: max(values) for role, values in sorted(setup.items())},
    }


def _uncontrolled_failure(scenario, supervisor):
    """Return the failure line for drones flown without their controller or PID, or None.

    In lockstep a late setpoint counts too: lockstep means every step waits for every drone.
    """
    period = 1.0 / scenario.pid_hz
    kinds = [("on its PID's failsafe, without its controller", supervisor.failsafe_steps),
             ('with stopped rotors, without its PID', supervisor.stopped_steps)]
    if scenario.clock == 'lockstep':
        kinds.append(('on a late setpoint (lockstep broken)', supervisor.late_setpoint_steps))
    parts = []
    for what, steps in kinds:
        drones = np.flatnonzero(steps)
        if drones.size:
            each = ', '.join(f'{i}: {steps[i] * period:.2f} s' for i in drones[:6])
            more = f' and {drones.size - 6} more' if drones.size > 6 else ''
            parts.append(f'{drones.size} drone(s) flew {what} ({each}{more})')
    return '; '.join(parts) or None


def _ros_results(args, scenario, model, supervisor, deaths, restarts, failure, started, ended,
                 startup_limit_s):
    """Return (summary, t, position, velocity) of the flight the bring-up's node recorded.

    A flight that ran to its end still fails (``completed: false``, the ``failure`` line) when
    a drone flew without its controller or its PID, as the states flag it.
    """
    k = supervisor.last_step
    wall = ended - (supervisor.first_state_wall or started)
    sim_time = max(k, 0) / scenario.pid_hz
    period = 1.0 / scenario.pid_hz
    if failure is None:
        failure = _uncontrolled_failure(scenario, supervisor)
    first = supervisor.first_uncontrolled
    summary = {**_summary_base(args, scenario, model, 'ros'), **supervisor.metrics.summary(),
               'sim_time_s': sim_time, 'wall_time_s': wall,
               'real_time_factor': _flight_rate(supervisor, ended, scenario.pid_hz),
               # from the bring-up's start to step 1: every node ready, step 0 answered
               'start_wait_s': (supervisor.flight_wall - started
                                if supervisor.flight_wall else None),
               'startup': _startup(supervisor, started, startup_limit_s),
               'failsafe_s_per_drone': (supervisor.failsafe_steps * period).tolist(),
               'late_setpoint_s_per_drone': (supervisor.late_setpoint_steps * period).tolist(),
               'rotors_stopped_s_per_drone': (supervisor.stopped_steps * period).tolist(),
               'first_uncontrolled_s_per_drone': [None if s < 0 else s * period
                                                  for s in first.tolist()],
               'late_inputs': supervisor.late_inputs,
               'late_inputs_per_drone': supervisor.late_per_drone, 'node_deaths': deaths,
               'node_restarts': restarts, 'rejected_messages': supervisor.rejected,
               'diagnostics': dict(sorted(supervisor.diagnostics.items())),
               'contacts': supervisor.metrics.contacts,
               'missing_states': int(np.isnan(supervisor.position[:k + 1, :, 0]).any(axis=1)
                                     .sum()),
               'completed': failure is None, 'failure': failure}
    t = np.arange(k + 1) / scenario.pid_hz
    return summary, t, supervisor.position[:k + 1], supervisor.velocity[:k + 1]


class _Progress:
    """Live progress on stderr: sim time, real-time factor, drones at goal, collisions."""

    def __init__(self, scenario, quiet=False):
        self.quiet = quiet
        self.scenario = scenario
        self.bar = None
        self.last = 0.0
        if not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=round(scenario.duration_s, 3), unit='s sim', file=sys.stderr,
                            bar_format='{l_bar}{bar}| {n:.1f}/{total:.1f} s sim [{elapsed}'
                                       '{postfix}]', mininterval=0.5)

    def log(self, text, always=False):
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        elif not self.quiet or always or text.startswith('warning'):
            print(text, file=sys.stderr)

    def update(self, supervisor):
        now = time.monotonic()
        if self.bar is None or now - self.last < 0.5 or supervisor.first_state_wall is None:
            return
        self.last = now
        sim_time = max(supervisor.last_step, 0) / self.scenario.pid_hz
        m = supervisor.metrics
        self.bar.n = round(sim_time, 3)
        self.bar.set_postfix_str(f'{_flight_rate(supervisor, now, self.scenario.pid_hz):.1f}x '
                                 'real time, at goal '
                                 f'{m.drones_at_goal()}/{len(m.ids)}, collisions '
                                 f'{m.collisions}', refresh=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def main(argv=None):
    """Entry point of ``ros2 run swarm_sim swarm_up``; returns the exit status."""
    try:
        return _main(argv)
    except KeyboardInterrupt:   # Ctrl-C before the flight's handlers (loading the model)
        print('error: interrupted (Ctrl-C) before the flight started; nothing was started',
              file=sys.stderr)
        return 130


def _main(argv):
    args = build_parser().parse_args(argv)
    try:
        scenario_file, scenario, model, policy = _check_args(args)
        reward = RewardParams.from_yaml(reward_config_path())
    except (UsageError, ValueError, OSError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    if args.dry_run:
        try:
            dry_run(args, scenario_file, scenario, model)
        except UsageError as error:
            print(f'error: {error}', file=sys.stderr)
            return 2
        return 0
    if args.episode.transport == 'inproc':
        return report(args, scenario, model,
                      *run_inproc(args, scenario, model, policy, reward))
    del policy  # each controller node loads its own
    try:
        return run_ros(args, scenario_file, scenario, model, reward)
    except UsageError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2


def report(args, scenario, model, summary, t, position, velocity, failure=None):
    """Write the run folder (and the video), print the outcome; return the exit status."""
    title = (f'{scenario.name}: {scenario.n_drones} drones, {args.episode.controller} '
             f'({model}), noise {args.episode.noise.position_sigma:g}, {summary["transport"]}')
    world = world_arrays(scenario)
    files = write_run_folder(args.output, summary, t, position, velocity, world, title=title)
    if args.video:
        from swarm_sim.tools.video import write_video

        files['video'] = write_video(Path(args.output) / 'flight.gif', t, position, world,
                                     summary['contacts'], title=title)
    distances = summary['final_goal_distance_m']
    print(json.dumps({k: summary[k] for k in (
        'drones_at_goal', 'collisions', 'episode_reward', 'real_time_factor', 'late_inputs')}))
    print(f'{summary["drones_at_goal"]}/{scenario.n_drones} drones at the goal '
          f'(max distance {max(distances):.2f} m), {summary["collisions"]} collisions, reward '
          f'{summary["episode_reward"]:.1f}, {summary["real_time_factor"]:.1f}x real time; '
          f'run folder {files["summary"].parent} (plot: {files["plot"]}'
          + (f', video: {files["video"]}' if 'video' in files else '') + ')')
    if failure:
        print(f'error: {failure}; the run folder holds what was recorded', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
