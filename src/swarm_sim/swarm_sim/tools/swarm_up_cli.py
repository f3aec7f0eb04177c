"""swarm_up's command line: its flags, their checks, the episode spec they build, the run's report.

The entry point and the in-process flight are :mod:`swarm_sim.tools.swarm_up`; the ROS flight
:mod:`swarm_sim.tools.swarm_up_ros`.
"""

import argparse
from dataclasses import asdict
import json
import math
import os
from pathlib import Path
import sys
import time

from swarm_sim.core.perception import MOTIONS
from swarm_sim.core.resources import scenario_path
from swarm_sim.core.scenario import load_scenario, MAX_DRONES
from swarm_sim.core.world import world_arrays
from swarm_sim.ros.live import DEFAULT_PORT
from swarm_sim.tools.bringup import (
    check_params_file,
    CONTROLLERS,
    parse_prefix,
    plan_graph,
    ProcessGraph,
    resolve_model,
)
from swarm_sim.tools.plugins import policy_factory
from swarm_sim.tools.run_output import _atomic_write, prepare_output_dir, write_run_folder


#: One process per node starts at most this many node processes per CPU core unless
#: ``--startup-timeout`` is given. Measured on 2 cores (benchmarks/startup.json, 2026-12-22):
#: N = 20 (62 processes, 31 per core) was ready in 58-65 s, N = 50 (152) was not within 180 s.
PROCESSES_PER_CORE = 32


class UsageError(Exception):
    """Bad command line or configuration: one line for the user, exit status 2."""


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds ``(default: X)`` where X is a value.

    A None default (the spec's or the scenario's, as the help text says) gets no suffix.
    """

    def _get_help_string(self, action):
        if action.default is None:
            return action.help
        return super()._get_help_string(action)


def build_parser():
    """Return the command-line parser of swarm_up."""
    parser = argparse.ArgumentParser(
        prog='ros2 run swarm_sim swarm_up',
        description='Bring up the whole swarm graph for a scenario (simulator, metrics, and per '
                    'drone a noise relay, a controller and a PID), fly one episode and write the '
                    'run folder (summary.json, states.npz, trajectory.png, logs/).',
        epilog='example: ros2 run swarm_sim swarm_up --drones 5 --controller gnn --model '
               'gnn_noise --noise 0.2 --output results/run',
        formatter_class=_HelpFormatter)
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
                             'gnn_robust_arrive, the model trained for noise, with --noise) or '
                             'Boids preset (default: default)')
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
    parser.add_argument('--mission', metavar='FILE', default=None,
                        help='fly the legs of a mission file (take-off, go_to, obstacles, '
                             'hold, land; swarm_sim.core.mission), a path or an installed name '
                             '(six_legs); the run ends with its last leg and summary.json has '
                             "each leg's result. With --scenario ground_start the drones start "
                             'on the ground')
    parser.add_argument('--until-stopped', action='store_true',
                        help='run until Ctrl-C, whatever the episode length, and command the '
                             'swarm meanwhile: ros2 service call /all/takeoff, ros2 action '
                             'send_goal /swarm/fly_to, ros2 topic pub /swarm/goal, ... (ROS '
                             'transport only; --timeout then defaults to none)')
    parser.add_argument('--clock', choices=('lockstep', 'realtime'), default=None,
                        help="clock mode; default the scenario's")
    parser.add_argument('--transport', choices=('ros', 'inproc'), default=None,
                        help='ros: the ROS 2 graph (default); inproc: the same cores without '
                             'ROS')
    parser.add_argument('--batched', action='store_true',
                        help='with --transport inproc: one policy call for every drone per tick '
                             'instead of one per drone as the controller nodes do (several '
                             'times faster for the GNN; equal to the per-drone commands to float '
                             "rounding, so the trajectories can part from the ROS graph's)")
    parser.add_argument('--compose', action='store_true',
                        help='compose every node in this process instead of a process per node')
    parser.add_argument('--per-drone', action='store_true',
                        help="one process per drone holding its relay, controller and PID (a "
                             "drone's own computer; ros2 run swarm_sim drone_stack), beside "
                             "the simulator's and the metrics node's, instead of a process per "
                             'node')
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
    parser.add_argument('--timeout', type=float, default=None,
                        help='give up when the episode has not ended after this long [s wall]; '
                             'default 600, none with --until-stopped')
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
        ('model', 'model'), ('transport', 'transport'), ('mission', 'mission'))
        if getattr(args, flag) is not None}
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
    if controller != base.controller and args.model is None:   # the file's model is another's
        changes['model'] = None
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
    if args.per_drone and (args.compose or episode.transport == 'inproc'):
        raise UsageError('--per-drone runs a process per drone: drop --compose and --transport '
                         'inproc')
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
    if args.timeout is None:
        args.timeout = math.inf if args.until_stopped else 600.0
    if args.until_stopped and episode.transport == 'inproc':
        raise UsageError('--until-stopped waits for commands over ROS: drop --transport inproc '
                         '(an in-process run flies a --mission or the episode length)')
    if args.until_stopped and episode.mission is not None:
        raise UsageError('--until-stopped and --mission: give one (a mission ends with its last '
                         'leg)')
    args.legs = None
    if episode.mission is not None:
        from swarm_sim.core.mission import load_mission, MissionError
        from swarm_sim.core.resources import mission_path

        try:
            args.mission_file = mission_path(episode.mission)
            args.legs = load_mission(args.mission_file)
        except (FileNotFoundError, MissionError) as error:
            raise UsageError(f'--mission {error}') from None
    if args.batched and episode.transport != 'inproc':
        raise UsageError('--batched batches the in-process policy calls: add --transport inproc '
                         '(on the ROS graph each controller node calls its own)')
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
    processes = (1 if args.per_drone else 3) * scenario.n_drones + 2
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
    specs = plan_graph(scenario_file, scenario, args.episode, recording=args.record,
                       markers=args.markers, params_file=args.params_file,
                       startup_timeout_s=startup_limit_s(args, scenario) + 30.0,
                       until_stopped=args.until_stopped)
    if args.per_drone:
        from swarm_sim.tools.drone_stack import group_by_drone

        specs = group_by_drone(specs, Path(args.output) / 'logs' / 'stacks')
    return specs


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
        'process_per_drone': bool(args.per_drone) if transport == 'ros' else None,
        'batched': bool(args.batched) if transport == 'inproc' else None,
        'noise': asdict(episode.noise), 'filter_sigma': episode.perception.filter_sigma,
        'filter_motion': episode.perception.filter_motion,
        'shield': episode.shielded,
        'scenario': scenario.name,
        # the radius drones_at_goal counts within; auto: packing_tolerance(n_drones)
        'goal_tolerance_m': scenario.goal_tolerance,
        'goal_tolerance_auto': scenario.goal_tolerance_auto,
        'mission': args.episode.mission, 'until_stopped': bool(args.until_stopped),
        'start_on_ground': scenario.start_on_ground,
    }


def report(args, scenario, model, summary, t, position, velocity, failure=None):
    """Write the run folder (and the video), print the outcome; return the exit status."""
    title = (f'{scenario.name}: {scenario.n_drones} drones, {args.episode.controller} '
             f'({model}), noise {args.episode.noise.position_sigma:g}, {summary["transport"]}')
    world = world_arrays(scenario)
    files = write_run_folder(args.output, summary, t, position, velocity, world, title=title)
    if args.video:
        from swarm_sim.tools.video import write_video

        files['video'] = write_video(Path(args.output) / 'flight.gif', t, position, world,
                                     summary, title=title)
    distances = summary['final_goal_distance_m']
    for leg in summary.get('legs') or ():
        print(f"leg {leg['leg']} {leg['kind']}: {leg['outcome']} after {leg['duration_s']:.1f} s, "
              f"{leg['at_goal']}/{scenario.n_drones} at the goal, {leg['contacts']} contacts"
              + (f" ({leg['reason']})" if 'reason' in leg else ''))
    print(json.dumps({k: summary[k] for k in (
        'drones_at_goal', 'collisions', 'episode_reward', 'real_time_factor', 'late_inputs')}))
    tolerance = (f'within {scenario.goal_tolerance:.2f} m'
                 + (' (goal_tolerance auto)' if scenario.goal_tolerance_auto else ''))
    print(f'{summary["drones_at_goal"]}/{scenario.n_drones} drones at the goal {tolerance} '
          f'(max distance {max(distances):.2f} m), {summary["collisions"]} collisions, reward '
          f'{summary["episode_reward"]:.1f}, {summary["real_time_factor"]:.1f}x real time; '
          f'run folder {files["summary"].parent} (plot: {files["plot"]}'
          + (f', video: {files["video"]}' if 'video' in files else '') + ')')
    if failure:
        print(f'error: {failure}; the run folder holds what was recorded', file=sys.stderr)
        return 1
    return 0


class Progress:
    """Live progress on stderr: sim time, real-time factor, drones at goal, collisions."""

    def __init__(self, scenario, quiet=False, length_s=None):
        self.quiet = quiet
        self.scenario = scenario
        self.bar = None
        self.last = 0.0
        if not quiet:
            from tqdm import tqdm

            total = scenario.duration_s if length_s is None else length_s
            bounded = math.isfinite(total)
            self.bar = tqdm(total=round(total, 3) if bounded else None,
                            unit='s sim', file=sys.stderr,
                            bar_format=('{l_bar}{bar}| {n:.1f}/{total:.1f} s sim [{elapsed}'
                                        '{postfix}]') if bounded else
                            '{n:.1f} s sim [{elapsed}{postfix}]', mininterval=0.5)

    def log(self, text, always=False):
        """Print one line on stderr (under the bar; quiet: warnings and ``always`` only)."""
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        elif not self.quiet or always or text.startswith('warning'):
            print(text, file=sys.stderr)

    def update(self, supervisor):
        """Redraw the bar from ``supervisor``'s state, at most twice a second."""
        now = time.monotonic()
        if self.bar is None or now - self.last < 0.5 or supervisor.first_state_wall is None:
            return
        self.last = now
        sim_time = max(supervisor.last_step, 0) / self.scenario.pid_hz
        m = supervisor.metrics
        self.bar.n = round(sim_time, 3)
        self.bar.set_postfix_str(f'{flight_rate(supervisor, now, self.scenario.pid_hz):.1f}x '
                                 'real time, at goal '
                                 f'{m.drones_at_goal()}/{len(m.ids)}, collisions '
                                 f'{m.collisions}', refresh=True)

    def close(self):
        """Remove the bar."""
        if self.bar is not None:
            self.bar.close()


def flight_rate(supervisor, ended, pid_hz):
    """Sim seconds per wall second from step 1 on.

    Step 0 waits for every drone to answer it (DDS discovery: 0.1-3 s), in both clock modes;
    that wait says nothing about how fast the graph flies, so it is part of ``start_wait_s``.
    """
    if supervisor.flight_wall is None or supervisor.last_step < 2:
        return 0.0
    flown = (supervisor.last_step - 1) / pid_hz
    return flown / max(ended - supervisor.flight_wall, 1e-9)
