"""ROS 2 node of the PyBullet swarm simulator: owns time, publishes the truth, takes rotor speeds.

A thin adapter over :class:`swarm_sim.core.physics.SwarmPhysics`. Per PID period (default 40 Hz,
six 240 Hz physics steps) it publishes ``/clock``, ``/drone<i>/odom``, ``/swarm/states`` and the
period's ``/swarm/events``; ``/swarm/world`` is latched. It consumes ``/drone<i>/motor_rpm`` and
serves ``/swarm/reset``.

Start-up, in both clock modes: step 0 is published once every drone's relay, controller and PID
said it is ready on ``/swarm/ready`` (``ready_roles``; each set up, its model loaded, its topics
connected) and the simulator itself sees each drone's PID and subscribers. Past
``startup_timeout_s`` (by default 30 s + 3 s per drone) it starts anyway with one error line
naming the nodes not ready; their drones then fly on their PIDs' failsafe, which the states
flag (``FLAG_FAILSAFE``; ``FLAG_LATE_SETPOINT`` for a setpoint of an earlier control period), so
the bring-up reports them.

Clock modes (docs/design.md "Time and lockstep"):

- ``lockstep``: the state of step k is published, then the node waits until every live drone's
  ``MotorCommand`` for step k arrived, applies them and advances. A drone is live while its
  ``motor_rpm`` topic has a publisher. When no command arrives within ``resend_s`` the state is
  published again (reliable topics drop what is sent before a subscriber matched); after
  ``lockstep_timeout_s`` the step advances anyway, the missing drones count late inputs and
  are not waited for again until they answer (a hung PID costs one timeout, not one per step).
- ``realtime``: a wall-clock timer advances one PID period per tick with the latest commands.
  Step 0 is a handshake as in lockstep: it is re-published until every live drone's command
  for it arrived (at most ``first_step_timeout_s``), so that the wall clock starts with every
  drone's controller and PID connected, not while DDS discovery is still under way.

Commands (``swarm_sim.ros.commands``): take-off, landing, goals (``/all/go_to``, ``/swarm/goal``,
the ``/swarm/fly_to`` action) and obstacles change the world at a step's boundary; each change
republishes ``/swarm/world`` (version + 1) before the first state simulated in it, which names
the version. ``mission`` flies a mission file's legs (``swarm_sim.core.mission``) the same way,
one after the other, publishing each leg's result as a ``LEG_END`` event; the episode ends with
its last leg. ``until_stopped`` runs until the node is stopped. Ground contacts of drones on the
ground, taking off or landing are no collisions.

In both modes a drone whose last command is older than ``motor_timeout_s`` of sim time gets its
rotors stopped (a dead flight stack does not hover). Commands with another drone's id,
non-finite speeds, a step ahead of the simulator or older than the drone's last command are
rejected and counted (``/diagnostics``). Once the episode ended the last state is re-published
every ``resend_s``: a heartbeat, so that the nodes can tell an ended episode from a dead
simulator.
"""

from collections import deque
import math
import time

from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from swarm_msgs.msg import MotorCommand, NodeReady, SwarmEvent, SwarmState, World
from swarm_msgs.srv import ResetEpisode
from swarm_sim.core.arrays import MessageError
from swarm_sim.core.command import Commander, counts_as_contact
from swarm_sim.core.lockstep import FLIGHT_STACK, ReadyRoster, StepBarrier, TickMonitor
from swarm_sim.core.mission import load_mission, mission_time_limit, MissionError, MissionRunner
from swarm_sim.core.physics import DRONE_DRONE, DRONE_GROUND, SwarmPhysics
from swarm_sim.core.resources import mission_path
from swarm_sim.core.scenario import MAX_DRONES
from swarm_sim.ros import qos
from swarm_sim.ros.codec import (
    fill_swarm_state,
    fill_world,
    OdometryWriter,
    read_motor_command_cdr,
    seconds_to_stamp,
    stamp_to_ns,
)
from swarm_sim.ros.commands import CommandServer
from swarm_sim.ros.health import Health
from swarm_sim.ros.lifecycle import run_node
from swarm_sim.ros.params import ConfigError, declare, load_node_scenario, Param


_EVENT_KIND = {
    DRONE_DRONE: SwarmEvent.COLLISION_DRONE_DRONE,
    DRONE_GROUND: SwarmEvent.COLLISION_GROUND,
}


class SimNode(Node):
    """PyBullet simulator of a Crazyflie 2.x swarm; publishes /clock and the true state."""

    PARAMS = [
        Param('scenario', 'deployment',
              'scenario YAML: a file path, or the name of one installed with swarm_sim'),
        Param('n_drones', 0, "number of drones; 0 keeps the scenario's", 0, MAX_DRONES),
        Param('clock', '', "clock mode; empty keeps the scenario's",
              choices=('', 'lockstep', 'realtime')),
        Param('seed', -1, "episode seed; -1 keeps the scenario's", -1, 2**31 - 1),
        Param('duration_s', 0.0, "episode length [s sim time]; 0 keeps the scenario's",
              0.0, 1e6),
        Param('lockstep_timeout_s', 0.0,
              "lockstep: longest wait for a drone's command [s wall]; 0 keeps the scenario's",
              0.0, 600.0),
        Param('first_step_timeout_s', 15.0,
              'longest wait for the commands of step 0, while the nodes may still be '
              "discovering each other (above the PID node's first_tick_wait_s) [s wall]; in "
              'realtime the wall clock starts after it',
              0.0, 600.0),
        Param('resend_s', 0.2,
              'lockstep, and step 0 in realtime: re-publish the current state after this long '
              'without progress [s wall]',
              0.01, 60.0),
        Param('startup_timeout_s', -1.0,
              "wait at most this long for every drone's flight stack to be ready before step 0 "
              '(ready_roles on /swarm/ready, each PID connected) [s wall]; past it the episode '
              "starts anyway and the drones not ready fly on their PIDs' failsafe (FLAG_FAILSAFE "
              'in the states); -1: 30 s + 3 s per drone', -1.0, 3600.0),
        Param('ready_roles', ','.join(FLIGHT_STACK),
              "comma-separated roles of each drone's flight stack that step 0 waits for "
              f"(swarm_msgs/NodeReady on /swarm/ready; some of {', '.join(FLIGHT_STACK)}); "
              "empty: none, only each PID's motor_rpm publisher"),
        Param('min_odom_subscribers', 1,
              'start-up: wait until each /drone<i>/odom has this many subscribers', 0, 100),
        Param('min_state_subscribers', 0,
              'start-up: wait until /swarm/states has this many subscribers', 0, 100_000),
        Param('motor_timeout_s', 0.5,
              'stop the rotors of a drone whose last command is older than this [s sim time]',
              0.0, 1e6),
        Param('realtime_factor', 1.0, 'realtime: sim speed relative to the wall clock',
              0.01, 100.0),
        Param('clock_hz', 0, '/clock publication rate [Hz]; 0: every PID step. Nodes read '
              'no time from their clocks for control, so a lower rate only coarsens log stamps '
              'and saves every node a callback per step', 0, 10_000),
        Param('gui', False, 'open the PyBullet GUI (needs a display)'),
        Param('mission', '',
              'mission YAML to fly (swarm_sim.core.mission): a file path, or the name of one '
              'installed with swarm_sim; the episode ends with its last leg; empty: none'),
        Param('until_stopped', False,
              'run until the node is stopped, ignoring the episode length: command the swarm '
              'with /all/takeoff, /swarm/fly_to, /swarm/goal, ...'),
        Param('per_drone_commands', True,
              'also serve /drone<i>/takeoff and /drone<i>/land (two services per drone)'),
    ]

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        cfg = declare(self, self.PARAMS)
        self.scenario = load_node_scenario(
            cfg['scenario'], cfg['n_drones'], cfg['clock'], cfg['seed'], cfg['duration_s'],
            cfg['lockstep_timeout_s'])
        self.cfg = cfg
        sc = self.scenario
        self.lockstep = sc.clock == 'lockstep'
        self.n = sc.n_drones
        self.substeps = sc.physics_steps_per_pid
        self.pid_period = 1.0 / sc.pid_hz
        self.legs = None
        if cfg['mission']:
            try:
                self.legs = load_mission(mission_path(cfg['mission']))
            except (FileNotFoundError, MissionError) as error:
                raise ConfigError(str(error)) from None
        length = mission_time_limit(self.legs) if self.legs else sc.duration_s
        self.max_step = None if cfg['until_stopped'] else round(length * sc.pid_hz)
        if cfg['clock_hz'] and sc.pid_hz % cfg['clock_hz']:
            raise ConfigError(f"clock_hz={cfg['clock_hz']} does not divide pid_hz={sc.pid_hz}")
        self.clock_every = sc.pid_hz // cfg['clock_hz'] if cfg['clock_hz'] else 1
        self.physics = SwarmPhysics.from_scenario(sc, gui=cfg['gui'])

        state_qos = qos.state_qos(sc.clock)
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', qos.CLOCK)
        self.states_pub = self.create_publisher(SwarmState, '/swarm/states', state_qos)
        self.world_pub = self.create_publisher(World, '/swarm/world', qos.WORLD)
        self.events_pub = self.create_publisher(SwarmEvent, '/swarm/events', qos.EVENTS)
        self.odom_pubs = [self.create_publisher(Odometry, f'/drone{i}/odom', state_qos)
                          for i in range(self.n)]
        self.rpm_topics = [f'/drone{i}/motor_rpm' for i in range(self.n)]
        for i, topic in enumerate(self.rpm_topics):
            self.create_subscription(MotorCommand, topic,   # raw: decoded with struct
                                     lambda data, i=i: self._on_rpm(i, data), qos.COMMAND,
                                     raw=True)
        self.create_service(ResetEpisode, '/swarm/reset', self._on_reset)
        self.commands = CommandServer(self, per_drone=cfg['per_drone_commands'])

        self.ids = np.arange(self.n, dtype=np.int32)
        self.late_inputs = np.zeros(self.n, dtype=np.int64)
        self.health = Health(self)
        # Start-up: step 0 waits until every drone's relay, controller and PID said it is ready.
        roles = [r.strip() for r in cfg['ready_roles'].split(',') if r.strip()]
        try:
            self.roster = ReadyRoster(self.n, roles)
        except ValueError as error:
            raise ConfigError(f'ready_roles={cfg["ready_roles"]!r}: {error}') from None
        self.startup_timeout_s = cfg['startup_timeout_s'] if cfg['startup_timeout_s'] >= 0 \
            else 30.0 + 3.0 * self.n
        self.create_subscription(NodeReady, '/swarm/ready', self._on_ready, qos.READY_READER)
        self._created = time.monotonic()
        self._waiting_logged = self._created
        # Lockstep: which drones' commands a step waits for, and for how long (a drone that let
        # a step time out is not waited for until it answers again).
        self.barrier = StepBarrier(self.n, sc.lockstep_timeout_s, cfg['first_step_timeout_s'],
                                   cfg['resend_s'], self.startup_timeout_s,
                                   now=self._created)
        self.pacing = TickMonitor(self.pid_period / cfg['realtime_factor'])
        # Wall-clock health: odom-to-command latency of each drone's answer to the state just
        # published [s], and the intervals between realtime ticks [s] (late ticks miss periods).
        self.latencies = deque(maxlen=100_000)
        self.tick_intervals = deque(maxlen=100_000)
        # Odometry goes out serialized straight from the state arrays (no message objects).
        self._odom_writers = [OdometryWriter('world', f'drone{i}') for i in range(self.n)]
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._reset_episode()
        self._started = False
        period = self.pid_period / cfg['realtime_factor'] if not self.lockstep else 0.02
        self._timer = self.create_timer(period, self._on_timer, clock=self._wall)
        self.get_logger().info(
            f'{sc.name}: {self.n} drones, {sc.clock}, {sc.physics_hz}/{sc.pid_hz}/{sc.ctrl_hz} '
            f'Hz physics/PID/controller, {sc.duration_s:g} s')

    # -- episode ----------------------------------------------------------------------------

    def _reset_episode(self):
        self.step = 0
        self.physics.reset(seed=self.scenario.seed)
        self.rpm = np.array(self.physics.rpm)
        self.last_command_step = np.zeros(self.n, dtype=np.int64)
        self.collided = np.zeros(self.n, dtype=bool)
        self.at_goal = np.zeros(self.n, dtype=bool)
        self.motor_stale = np.zeros(self.n, dtype=bool)
        self.source = np.zeros(self.n, dtype=np.uint8)   # MotorCommand.SOURCE_* applied
        self.finished = False
        self.barrier.reset(time.monotonic())
        self.commander = Commander(self.scenario)
        self.physics.set_obstacles(self.commander.obstacles)
        self.mission = None if self.legs is None else MissionRunner(
            self.legs, self.commander, self.scenario.ctrl_hz)
        self._world_version = None
        self._apply_commands()

    def _on_reset(self, request, response):
        # The world (drones, obstacles, topics) is built at start-up: a reset restarts the
        # episode in it, with a new seed if asked; another world needs a new simulator.
        if request.n_drones not in (0, self.n) or (
                request.scenario and request.scenario != self.cfg['scenario']):
            response.success = False
            response.message = ('a reset keeps the scenario and the drone count; restart the '
                                'simulator for another scenario or drone count')
            return response
        if request.seed >= 0:
            self.scenario = self.scenario.replace(seed=int(request.seed))
        self._reset_episode()
        self.event(SwarmEvent.EPISODE_START, detail=f'seed {self.scenario.seed}')
        self._publish_state()
        response.success, response.message, response.step = True, 'episode reset', 0
        return response

    @property
    def now_s(self):
        """Sim time of the current state [s]."""
        return self.step * self.pid_period

    def _apply_commands(self):
        """Apply the queued commands and the mission at the current state.

        Publishes the world if they changed it, before the state that names its version.
        """
        t = self.now_s
        self.commands.apply(t, self.physics.state().position, self.mission)
        if self.commander.version != self._world_version:
            self._world_version = self.commander.version
            self.physics.set_obstacles(self.commander.obstacles)
            self.world_pub.publish(fill_world(World(), t, self.commander.world))

    # -- inputs -----------------------------------------------------------------------------

    def _on_rpm(self, i, data):
        topic = self.rpm_topics[i]
        try:
            msg = read_motor_command_cdr(data)
        except MessageError as error:
            return self.health.reject(topic, str(error))
        if msg.drone_id != i:
            return self.health.reject(topic, f'drone_id {msg.drone_id} on drone {i} topic')
        if not all(map(math.isfinite, msg.rpm)):
            return self.health.reject(topic, 'non-finite rotor speeds')
        if msg.step > self.step:
            return self.health.reject(topic, f'step {msg.step} is ahead of the simulator '
                                             f'({self.step})')
        if self.barrier.answers_again(i, msg.step, self.step):
            self.get_logger().info(f'drone {i} answers again: waiting for it again')
        if self.lockstep and msg.step != self.step:
            return  # a duplicate of an earlier step
        if msg.step < self.last_command_step[i]:
            return self.health.reject(topic, f'step {msg.step} is older than the last command '
                                             f'({self.last_command_step[i]})')
        top = self.physics.params.max_rpm
        self.rpm[i] = [min(max(r, 0.0), top) for r in msg.rpm]
        self.source[i] = msg.source
        if msg.step == self.step and not self.barrier.received[i] and \
                self.barrier.last_publish is not None:
            self.latencies.append(time.monotonic() - self.barrier.last_publish)
        self.last_command_step[i] = msg.step
        self.barrier.arrived(i)
        if self.lockstep and self._started and not self.finished and self.barrier.all_in():
            self._advance()

    # -- time -------------------------------------------------------------------------------

    def _on_timer(self):
        now = time.monotonic()
        barrier = self.barrier
        if not self._started:
            if barrier.start_due(now, self._ready()):
                self._start(now)
            elif now - self._waiting_logged > 10.0:
                self._waiting_logged = now
                self.get_logger().info(
                    f'waiting for {len(self.roster.missing())} nodes to be ready: '
                    f'{self.roster.describe_missing()}')
            return
        if self.finished:
            # A heartbeat: the last state again, so that the nodes can tell an episode that
            # ended from a simulator that is gone (they warn after a second of silence).
            if barrier.resend_due(now):
                self._publish_state()
            return
        # Real time paces itself from step 1 on. Step 0 is a handshake in both modes: seeing a
        # PID's publisher does not mean its commands reach the simulator yet (discovery runs per
        # direction and per pair of processes), and a drone with no command for
        # motor_timeout_s gets its rotors stopped; so step 0 is re-sent until every drone's
        # command for it came back through its controller and PID.
        if not self.lockstep and (self.step or self.pacing.last is not None):
            interval, missed = self.pacing.tick(now)
            if interval is not None:
                self.tick_intervals.append(interval)
            if missed:
                self.health.count('missed periods')
            self._advance()
            return
        if barrier.live_check_due(now):
            # A drone whose PID is gone is not waited for. Graph queries are not free (each
            # walks the graph cache: at 50 drones composed, asking for every drone each 0.2 s
            # took 4.6 % of the flight's samples under py-spy), so only a step that waits
            # asks, and only about the drones it waits for.
            waiting = barrier.waiting_for()
            barrier.set_live([self.count_publishers(self.rpm_topics[i]) > 0 for i in waiting],
                             now, drones=waiting)
        waited = barrier.waited(now)
        decision = barrier.decide(now, self.step)
        if decision == barrier.ADVANCE:
            self._advance()
        elif decision == barrier.GIVE_UP:
            slow = barrier.give_up()
            self.get_logger().warning(
                f'drones {slow.tolist()} sent no motor command for step {self.step} within '
                f'{barrier.timeout_s(self.step):g} s: not waiting for them until they answer '
                'again')
            self._advance()
        elif decision == barrier.RESEND:
            self._publish_state()
        if not self.lockstep and self.step == 1:
            self.get_logger().info(f'step 0 answered after {waited:.2f} s: real time starts')

    def _on_ready(self, msg):
        if not self.roster.announce(msg.role, msg.drone_id, time.monotonic(), msg.setup_s):
            self.get_logger().warning(
                f'{msg.node} announced itself as {msg.role!r} of drone {msg.drone_id}, which '
                f'this simulator ({self.n} drones, waiting for {", ".join(self.roster.roles)}) '
                'does not wait for')

    def _start(self, now):
        self._started = True
        self.barrier.begin_wait(now)
        waited = now - self._created
        detail = f'seed {self.scenario.seed}'
        if self.roster.all_ready():
            last = ', '.join(f'{ReadyRoster.label(*key)} {t - self._created:.1f} s'
                             for key, t in self.roster.last(3))
            self.get_logger().info(f'episode started (seed {self.scenario.seed}) after '
                                   f'{waited:.1f} s of start-up; the last ready: {last}')
        else:
            missing = self.roster.describe_missing()
            detail += f'; not ready: {missing}'
            self.get_logger().error(
                f'not ready within startup_timeout_s={self.startup_timeout_s:g} s: {missing}; '
                "starting anyway: those drones fly on their PIDs' failsafe")
        self.event(SwarmEvent.EPISODE_START, detail=detail)
        self._publish_state()

    def _ready(self):
        if not self.roster.all_ready():
            return False
        if self.count_subscribers('/swarm/states') < self.cfg['min_state_subscribers']:
            return False
        return all(self.count_subscribers(f'/drone{i}/odom') >= self.cfg['min_odom_subscribers']
                   and self.count_publishers(t) > 0 for i, t in enumerate(self.rpm_topics))

    def _advance(self):
        # A drone whose command for this step is missing has a late input, whether the step
        # waited for it (lockstep, live) or not (its PID is gone, or realtime).
        if self.lockstep:
            missing = ~self.barrier.received
        else:
            missing = self.last_command_step < self.step - 1
        for i in np.flatnonzero(missing):
            self.late_inputs[i] += 1
            self.health.count('late inputs')
            self.event(SwarmEvent.LATE_INPUT, int(i),
                        detail=f'no motor command for step {self.step}')
        stale = (self.step - self.last_command_step) * self.pid_period > \
            self.cfg['motor_timeout_s']
        self.motor_stale = stale
        rpm = np.where(stale[:, None], 0.0, self.rpm)
        events = self.physics.step(rpm, self.substeps)
        self.step += 1
        self.barrier.advanced(time.monotonic())
        plans, t = self.commander.plans, self.now_s
        collided = 0
        for contact in events:
            if not counts_as_contact(plans, t, contact.kind, contact.a):
                continue   # on the ground, taking off or landing
            kind = _EVENT_KIND.get(contact.kind, SwarmEvent.COLLISION_DRONE_OBSTACLE)
            self.collided[contact.a] = True
            if contact.kind == DRONE_DRONE:
                self.collided[contact.b] = True
            collided += contact.kind != DRONE_GROUND
            if self.mission is not None:
                self.mission.add_contacts(1)
            self.event(kind, contact.a, contact.b, detail=contact.kind)
        self._apply_commands()
        self._publish_state()
        self.commands.after_state(t, self.physics.state().position, collided > 0)
        if self.mission is not None and self.mission.finished:
            self.finished = True
            self.get_logger().info(f'mission complete: {len(self.mission.results)} legs')
            self.event(SwarmEvent.EPISODE_END, detail='mission complete')
        elif self.max_step is not None and self.step >= self.max_step:
            self.finished = True
            c = self.health.counters
            self.get_logger().info(
                f'episode ended: {self.step} steps, late inputs {c["late inputs"]}, missed '
                f'periods {c["missed periods"]}, rejected commands {self.health.rejected}')
            self.event(SwarmEvent.EPISODE_END,
                        detail=f'time limit {self.scenario.duration_s:g} s; late inputs '
                               f'{int(self.late_inputs.sum())}')

    # -- outputs ----------------------------------------------------------------------------

    def event(self, kind, drone_id=-1, other_id=-1, detail=''):
        """Publish one ``SwarmEvent`` stamped with the current step."""
        msg = SwarmEvent(step=self.step, kind=kind, drone_id=int(drone_id),
                         other_id=int(other_id), detail=detail)
        seconds_to_stamp(msg.header.stamp, self.step * self.pid_period)
        self.events_pub.publish(msg)

    def _publish_state(self):
        state = self.physics.state()
        t = self.step * self.pid_period
        world = self.commander.world
        planar = np.linalg.norm(state.position[:, :2] - world.goal[:2], axis=1)
        inside = planar <= world.goal_tolerance
        newly = inside & ~self.at_goal
        self.at_goal = inside if world.version else self.at_goal | inside
        for i in np.flatnonzero(newly):
            self.event(SwarmEvent.GOAL_REACHED, int(i), detail=f'{planar[i]:.3f} m')
        if self.step % self.clock_every == 0:
            clock = ClockMsg()
            seconds_to_stamp(clock.clock, t)
            self.clock_pub.publish(clock)
        # Alive: its flight stack commands its rotors (a drone whose rotors were stopped for
        # want of commands is not one the others should flock with). Sim time, not the DDS
        # graph, decides: lockstep runs stay repeatable.
        # The PID's failsafe, or a late setpoint, drove the step that led here.
        flags = (SwarmState.FLAG_ALIVE * (~self.motor_stale).astype(np.uint8)
                 | SwarmState.FLAG_COLLIDED * self.collided.astype(np.uint8)
                 | SwarmState.FLAG_AT_GOAL * self.at_goal.astype(np.uint8)
                 | SwarmState.FLAG_FAILSAFE * (self.source == MotorCommand.SOURCE_FAILSAFE)
                 .astype(np.uint8)
                 | SwarmState.FLAG_LATE_SETPOINT * (self.source == MotorCommand.SOURCE_LATE)
                 .astype(np.uint8))
        msg = fill_swarm_state(SwarmState(), self.step, t, self.ids, state.position,
                               state.velocity, flags, state.quaternion)
        msg.world_version = self.commander.version
        self.states_pub.publish(msg)
        pos, quat, vel, ang = (a.tolist() for a in (state.position, state.quaternion,
                                                    state.velocity, state.angular_velocity))
        stamp_ns = stamp_to_ns(msg.header.stamp)
        for i, writer in enumerate(self._odom_writers):
            self.odom_pubs[i].publish(writer.pack(stamp_ns, pos[i], quat[i], vel[i], ang[i]))
        self.barrier.published(time.monotonic())

    def destroy_node(self):
        """Close the physics client with the node."""
        self.physics.close()
        return super().destroy_node()


def main(args=None):
    """Entry point of ``ros2 run swarm_sim sim_node``."""
    return run_node(SimNode, args, prog='swarm_sim sim_node')


if __name__ == '__main__':
    raise SystemExit(main())
