"""Bringing up the swarm graph: which nodes, with which parameters, as processes or composed.

No launch files: :func:`plan_graph` lists the nodes of docs/design.md's topic graph for a scenario
(simulator, metrics, and per drone a noise relay, a controller and a PID), and the graph runs

- one process per node (:class:`ProcessGraph`), each started as ``ros2 run`` would: the
  executable resolved through the ament index, parameters as ``--ros-args``; or
- composed in this process on one executor (:class:`ComposedGraph`), the node classes found
  through the ``swarm_stack.nodes`` entry points of the packages (:mod:`.plugins`).
"""

from dataclasses import dataclass, replace
import fnmatch
import os
from pathlib import Path
import shlex
import signal
import subprocess
import time
from xml.sax.saxutils import escape

from swarm_sim.core.resources import mission_path
from swarm_sim.ros.params import yaml_scalar
from swarm_sim.tools.plugins import controllers, node_class


#: Up to this many drones the simulator also serves /drone<i>/takeoff and /drone<i>/land: two
#: services a drone cost start-up time one process per node (20 drones, two runs each: every
#: node ready after 76 and 80 s with them, 64 and 70 s without; docs/commands.md).
PER_DRONE_COMMANDS_MAX = 10


#: ``{name: ControllerKind}`` of the installed controller packages (:mod:`.plugins`).
CONTROLLERS = controllers()


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: ``ros2 run PACKAGE EXECUTABLE`` in ``namespace`` with ``params``."""

    package: str
    executable: str
    name: str
    namespace: str
    params: tuple   # ((name, value), ...)
    params_file: str | None = None   # --params-file, applied before (under) ``params``

    @property
    def label(self):
        """Fully qualified node name, e.g. ``/drone1/controller``."""
        return f'{self.namespace.rstrip("/")}/{self.name}'

    @property
    def is_simulator(self):
        """Whether this is the simulator, the node every other one waits for."""
        return self.package == 'swarm_sim' and self.executable == 'sim_node'

    @property
    def drone_id(self):
        """Drone id of a per-drone node, else None."""
        ns = self.namespace.strip('/')
        return int(ns[len('drone'):]) if ns.startswith('drone') else None

    def ros_args(self):
        """Return the ``--ros-args`` part of the command line."""
        args = ['--ros-args', '-r', f'__ns:={self.namespace}', '-r', f'__node:={self.name}']
        if self.params_file:   # first: rcl applies later arguments over earlier ones
            args += ['--params-file', self.params_file]
        for key, value in self.params:
            args += ['-p', f'{key}:={yaml_scalar(value)}']
        return args


def resolve_model(episode):
    """Return ``episode`` (an EpisodeSpec) with its model named: the controller's default.

    Under perception noise (any sigma of the relays > 0) the default is the model the
    controller package declares for noise (``noise_model``), if it has one.
    """
    if episode.model:
        return episode
    kind = CONTROLLERS[episode.controller]
    n = episode.noise
    noisy = max(n.position_sigma, n.velocity_sigma, n.goal_sigma, n.obstacle_sigma) > 0
    return replace(episode, model=kind.noise_model if noisy and kind.noise_model
                   else kind.default_model)


def plan_graph(scenario_file, scenario, episode=None, recording=False, markers=False,
               params_file=None, startup_timeout_s=None, until_stopped=False):
    """Return the NodeSpecs of the whole graph for ``scenario`` (a loaded Scenario).

    ``episode`` (a :class:`swarm_sim.core.spec.EpisodeSpec`; default its defaults) gives the
    controller and its model, every relay's noise, every controller's filter and shield
    (:func:`swarm_sim.core.spec.controller_parameters`); the scenario, loaded with the spec's
    overrides, gives the drone count, clock, seed and rates (the seed, combined with each
    drone id, seeds its relay's noise). ``recording``: the bring-up's node records the flight,
    so step 0 also waits for the recorder's subscription; ``markers``: the graph has a markers
    node (``/swarm/markers``, drawing drone 0's view); ``params_file`` goes to every node as
    ``--params-file``, under the graph's own values: what the graph sets (the scenario, its
    drone count, clock, seed and rates, the noise, the model, the filter and the shield) wins
    over the file (see :func:`check_params_file`); ``startup_timeout_s``: the simulator's
    (None: its default, 30 s + 3 s per drone); ``until_stopped``: the simulator runs until
    stopped, commanded at run time. The episode's ``mission`` goes to the simulator.
    """
    from swarm_sim.core.spec import controller_parameters, EpisodeSpec, relay_parameters

    episode = resolve_model(EpisodeSpec() if episode is None else episode)
    kind = CONTROLLERS[episode.controller]
    seed = scenario.seed
    clock = scenario.clock
    rates = (('clock', clock), ('pid_hz', scenario.pid_hz))
    # Step 0 waits for the whole graph: each odom read by a PID and a controller, the states by
    # every relay, the metrics node, the bring-up's supervisor and, when it records, its
    # recorder (which subscribes on its next scan of the graph). /clock at the controller rate:
    # control keys on message stamps, and 3N+1 clock callbacks per PID step are not free.
    sim_params = [('scenario', str(scenario_file)), ('n_drones', scenario.n_drones),
                  ('clock', clock), ('seed', seed), ('duration_s', float(scenario.duration_s)),
                  ('min_odom_subscribers', 2), ('min_state_subscribers',
                   scenario.n_drones + 2 + bool(recording) + bool(markers)),
                  ('clock_hz', scenario.ctrl_hz)]
    if startup_timeout_s is not None:
        sim_params.append(('startup_timeout_s', float(startup_timeout_s)))
    if episode.mission is not None:   # the simulator flies its legs
        sim_params.append(('mission', str(mission_path(episode.mission))))
    if until_stopped:
        sim_params.append(('until_stopped', True))
    if scenario.n_drones > PER_DRONE_COMMANDS_MAX:   # the swarm-wide commands stay
        sim_params.append(('per_drone_commands', False))
    specs = [
        NodeSpec('swarm_sim', 'sim_node', 'sim', '/', tuple(sim_params)),
        NodeSpec('swarm_sim', 'metrics_node', 'metrics', '/swarm',
                 (*rates, ('use_sim_time', True))),
    ]
    perception = controller_parameters(episode)
    if markers:   # drone 0's view as its controller has it (the markers node has no gain)
        specs.append(NodeSpec('swarm_sim', 'markers_node', 'markers', '/swarm', (
            *rates, ('ctrl_hz', scenario.ctrl_hz), ('use_sim_time', True),
            *((k, v) for k, v in perception if k != 'safety_gain'))))
    noise_params = relay_parameters(episode)
    for i in range(scenario.n_drones):
        ns = f'/drone{i}'
        common = (*rates, ('use_sim_time', True))
        specs += [
            NodeSpec('swarm_sim', 'noise_relay', 'noise_relay', ns,
                     (*common, ('publish_hz', scenario.ctrl_hz), ('seed', seed), *noise_params)),
            NodeSpec(kind.package, kind.executable, 'controller', ns,
                     (*common, ('ctrl_hz', scenario.ctrl_hz), (kind.model_param, episode.model),
                      *perception)),
            NodeSpec('swarm_sim', 'pid_node', 'pid', ns,
                     (*common, ('ctrl_hz', scenario.ctrl_hz))),
        ]
    if params_file:
        path = str(Path(params_file).resolve())   # the nodes may run elsewhere (--prefix)
        specs = [replace(spec, params_file=path) for spec in specs]
    return specs


def check_params_file(params_file, scenario, controller='gnn', markers=False):
    """Raise ConfigError (one line) unless ``params_file`` suits the graph of ``scenario``.

    Checks what each node would do at start-up, before anything starts: the file's layout, then
    for every node of the graph the names its sections give it (the rule of
    :func:`swarm_sim.ros.params.check_given`) and the types and ranges of the values that reach
    it. A value the graph sets itself never reaches the node, so it is not checked.
    """
    from swarm_sim.ros.params import (
        check_given,
        ConfigError,
        RCLPY_PARAMS,
        read_params_file,
        section_matches,
        type_mismatch,
    )

    sections = [(str(params_file), pattern, values)
                for pattern, values in read_params_file(params_file)]
    from swarm_sim.core.spec import EpisodeSpec

    for spec in plan_graph('', scenario, EpisodeSpec(controller=controller), markers=markers):
        params = node_class(spec.package, spec.executable).PARAMS
        by_name = {param.name: param for param in params}
        given = {}
        for _, pattern, values in sections:
            if section_matches(pattern, spec.label):
                given.update(values)
        check_given(spec.label, params, [*by_name, *RCLPY_PARAMS], given, sections)
        graph_set = {key for key, _ in spec.params}
        for name, value in given.items():
            if name in by_name and name not in graph_set:
                param = by_name[name]
                problem = type_mismatch(param, value)
                if not problem:
                    try:
                        param.check(value)
                    except ConfigError as error:
                        problem = str(error)
                if problem:
                    raise ConfigError(f'{spec.label}: {problem} (see its --help)')


#: Under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps announces a participant to the
#: unicast discovery ports of participant ids 0 to 31 on 127.0.0.1 only. Two participants that
#: both got an id of 32 or more never find each other: measured, 36 idle participants, then a
#: publisher and a subscriber started after them did not match in 20 s (2026-12-22). One process
#: per node has 3N + 3 participants, so from N = 10 on some drones' relay, controller and PID
#: could not see each other, and those drones never flew. rmw's LOCALHOST also replaces the
#: transports of a Fast DDS profile, so the profile below makes LOCALHOST itself.
LOCALHOST_PEERS = 32

_LOCALHOST_PROFILE = '''<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by swarm_up for one run: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST as rmw_fastrtps
     makes it (no multicast, unicast announcements to 127.0.0.1{peers}), with room for {range}
     participants instead of rmw's 32, over UDPv4 only: Fast DDS's shared-memory transport logs
     "Failed init_port ... open_and_lock_file failed" when many participants start at once on a
     busy machine (a 2 s lock timeout, eProsima/Fast-DDS#6117). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>swarm_udp</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>{range}</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="swarm_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>swarm_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4/></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
{locators}
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
'''


def discovery_environment(participants, folder, environ=None):
    """Return the environment a graph of ``participants`` needs to discover itself, and a note.

    Under LOCALHOST discovery (the stack's default), writes ``folder/fastdds_localhost.xml``:
    the same discovery with room for every participant (and 16 more: restarts, tools), over
    UDPv4; returns the variables that select it (``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``
    lets the profile's settings stand). A participant under rmw's own LOCALHOST (``ros2`` tools,
    tests) still finds the graph: the graph's participants announce themselves to its port.
    Returns ``({}, note)`` where the user chose the discovery (another range, a Fast DDS profile
    or a discovery server of their own); the note warns when so many participants may not all
    discover each other (else '').
    """
    environ = os.environ if environ is None else environ
    scope = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '') or 'LOCALHOST'
    if scope != 'LOCALHOST':
        return {}, ''
    if environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') or \
            environ.get('ROS_DISCOVERY_SERVER'):
        if participants <= LOCALHOST_PEERS:
            return {}, ''
        return {}, (f'warning: {participants} participants under LOCALHOST discovery with your '
                    'own Fast DDS profile (or discovery server): rmw_fastrtps announces to '
                    f'{LOCALHOST_PEERS} of them only, so some nodes may never discover each '
                    'other; use --compose, or give your profile a maxInitialPeersRange')
    peers = ['127.0.0.1'] + [p.strip() for p in environ.get('ROS_STATIC_PEERS', '').split(';')
                             if p.strip()]
    locators = '\n'.join(f'          <locator><udpv4><address>{escape(p)}</address></udpv4>'
                          '</locator>' for p in peers)
    path = Path(folder) / 'fastdds_localhost.xml'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_LOCALHOST_PROFILE.format(
        range=max(participants + 16, LOCALHOST_PEERS), locators=locators,
        peers=' and ROS_STATIC_PEERS' if len(peers) > 1 else ''))
    return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
            'FASTRTPS_DEFAULT_PROFILES_FILE': str(path.resolve())}, ''


def executable_path(package, executable):
    """Return the installed path of ``package``'s ``executable`` (as ``ros2 run`` finds it)."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise FileNotFoundError(f"package '{package}' not found: build the workspace and "
                                'source install/setup.bash') from None
    path = Path(prefix) / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"no executable '{executable}' in package '{package}'")
    return str(path)


def parse_prefix(text):
    """Parse ``GLOB=COMMAND`` (see :class:`ProcessGraph`) into (glob, argv); raise ValueError."""
    glob, sep, command = text.partition('=')
    argv = shlex.split(command)
    if not sep or not glob or not argv:
        raise ValueError(f'--prefix {text!r}: give GLOB=COMMAND, e.g. '
                         "'/drone0/*=ip netns exec host1'")
    return glob, argv


class ProcessGraph:
    """Every node in a process of its own; stdout/stderr of each go to ``log_dir``.

    ``prefixes`` is a list of (glob, argv): a node whose label matches the glob (fnmatch, e.g.
    ``/drone[01]/*``) is started as ``argv + its command``, like ``ros2 run --prefix``; the
    first match wins. It puts nodes in other network namespaces (``ip netns exec host1``),
    under a profiler (``py-spy record -o p.svg --``), or on a CPU (``taskset -c 1``).
    """

    def __init__(self, specs, log_dir, prefixes=()):
        self.specs = list(specs)
        self.log_dir = Path(log_dir)
        self.prefixes = list(prefixes)
        self.processes = {}
        self.reported = set()
        self.restarts = {}   # spec -> how often it was restarted
        self._commands = {}

    def _log_path(self, spec):
        return self.log_dir / f'{spec.label.strip("/").replace("/", "_")}.log'

    def command(self, spec):
        """Return the argv that starts ``spec``'s node (prefix included)."""
        argv = [executable_path(spec.package, spec.executable), *spec.ros_args()]
        for glob, prefix in self.prefixes:
            if fnmatch.fnmatchcase(spec.label, glob):
                return [*prefix, *argv]
        return argv

    def _spawn(self, spec, mode):
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        with open(self._log_path(spec), mode) as log:
            self.processes[spec] = subprocess.Popen(
                self._commands[spec], stdin=subprocess.DEVNULL, stdout=log,
                stderr=subprocess.STDOUT, env=env, start_new_session=True)

    def start(self, heard_simulator=None, timeout_s=30.0):
        """Start every node; raises FileNotFoundError before starting any if one is missing.

        With ``heard_simulator`` (a callable that spins the caller's node for a moment and says
        whether the simulator's data reached it), the simulator starts first and the other
        nodes once the caller hears it: the lockstep flight waits for the drones, not for the
        caller, and a reader whose side of DDS discovery comes late gets the states it missed
        seconds late (the caller's view of sim time with them). Raises TimeoutError when the
        simulator is not heard within ``timeout_s``; returns early, starting nothing else, if
        the simulator exits first (the caller sees it in :meth:`deaths`).
        """
        self._commands = {spec: self.command(spec) for spec in self.specs}
        self.log_dir.mkdir(parents=True, exist_ok=True)
        first = [s for s in self.specs if s.is_simulator] if heard_simulator else []
        for spec in first:
            self._spawn(spec, 'w')
        deadline = time.monotonic() + timeout_s
        while first and not heard_simulator():
            if any(self.processes[spec].poll() is not None for spec in first):
                return
            if time.monotonic() > deadline:
                raise TimeoutError(f'the simulator was not heard within {timeout_s:g} s')
        for spec in self.specs:
            if spec not in first:
                self._spawn(spec, 'w')

    def restart(self, spec):
        """Start the node of ``spec`` again (it died); its log goes on in the same file."""
        self.restarts[spec] = self.restarts.get(spec, 0) + 1
        self.reported.discard(spec)
        self._spawn(spec, 'a')

    def deaths(self):
        """Return the specs of nodes that exited since the last call, with their exit codes."""
        dead = []
        for spec, process in self.processes.items():
            code = process.poll()
            if code is not None and spec not in self.reported:
                self.reported.add(spec)
                dead.append((spec, code))
        return dead

    def kill(self, label, sig=signal.SIGKILL):
        """Send ``sig`` to the node called ``label`` (for fault-injection tests)."""
        for spec, process in self.processes.items():
            if spec.label == label and process.poll() is None:
                os.killpg(process.pid, sig)
                return True
        return False

    def _groups_alive(self):
        """Return the process groups (one per node, led by its first process) with a member.

        The whole group, not its leader: under ``--prefix`` the leader is the prefix command
        (``/usr/bin/time``, ``ip netns exec``), which can die first and leave the node behind.
        """
        for process in self.processes.values():
            process.poll()   # reap a dead leader: a zombie still counts as a member
        alive = []
        for process in self.processes.values():
            try:
                os.killpg(process.pid, 0)
                alive.append(process.pid)
            except ProcessLookupError:
                pass
            except PermissionError:
                alive.append(process.pid)
        return alive

    def stop(self, timeout_s=5.0):
        """Stop every node: SIGINT, then SIGTERM, then SIGKILL; never leaves orphans.

        Each signal goes to each node's whole process group, for as long as it has a member.
        """
        alive = self._groups_alive()
        for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 2.0)):
            for group in alive:
                try:
                    os.killpg(group, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            while alive and time.monotonic() < deadline:
                time.sleep(0.02)
                alive = [g for g in self._groups_alive() if g in alive]
            if not alive:
                break
        for process in self.processes.values():
            if process.poll() is None:
                process.wait(timeout=5.0)

    def kill_all(self):
        """SIGKILL every node's process group at once (a teardown that ran out of time)."""
        for group in self._groups_alive():
            try:
                os.killpg(group, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for process in self.processes.values():
            try:
                process.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                pass


class ComposedGraph:
    """Every node composed in this process, on the caller's executor."""

    def __init__(self, specs, executor, context=None):
        self.specs = list(specs)
        self.executor = executor
        self.context = context
        self.nodes = {}

    def start(self):
        """Instantiate every node and add it to the executor."""
        from rclpy.parameter import Parameter

        from swarm_sim.ros.params import check_overrides

        classes = [(spec, node_class(spec.package, spec.executable)) for spec in self.specs]
        for spec, cls in classes:
            overrides = [Parameter(key, value=value) for key, value in spec.params]
            kwargs = {'namespace': spec.namespace, 'parameter_overrides': overrides}
            if spec.params_file:   # rcl matches its sections, as for a process
                kwargs['cli_args'] = ['--ros-args', '--params-file', spec.params_file]
            if self.context is not None:
                kwargs['context'] = self.context
            node = cls(**kwargs)
            check_overrides(node, [spec.params_file] if spec.params_file else [])
            self.nodes[spec] = node
            self.executor.add_node(node)

    def deaths(self):
        """Composed nodes do not die on their own: always empty."""
        return []

    def kill(self, label):
        """Remove the node called ``label`` from the graph (for fault-injection tests)."""
        for spec, node in list(self.nodes.items()):
            if spec.label == label:
                self.executor.remove_node(node)
                node.destroy_node()
                del self.nodes[spec]
                return True
        return False

    def stop(self):
        """Destroy every node."""
        for node in self.nodes.values():
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes.clear()
