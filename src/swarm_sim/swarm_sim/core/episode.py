"""In-process episode runner: the ROS graph's loop with the same cores and no ROS.

Per PID step k (sim time t_k = k / pid_hz) it does what the nodes do, in the same order:
every drone's relay observes the truth through its :class:`NoiseChannel` and its controller
computes a setpoint on controller ticks; every PID turns its setpoint into rotor speeds; the
physics advances one PID period. Metrics take every state, as the bring-up's recorder does.
So a lockstep ROS run and an in-process run of the same scenario and seed give the same
trajectories (the system tests check it), and experiments can run thousands of episodes fast
(``--transport inproc``).
"""

from dataclasses import dataclass, field
import time

import numpy as np

from swarm_sim.core.command import Commander, counts_as_contact
from swarm_sim.core.guards import PlanHold, SetpointGuard
from swarm_sim.core.mission import mission_time_limit, MissionRunner
from swarm_sim.core.noise import NoiseChannel, Observation
from swarm_sim.core.physics import DRONE_DRONE, SwarmPhysics
from swarm_sim.core.pid import DronePid, VelocityPid
from swarm_sim.core.pipeline import DronePipeline, SwarmPipeline
from swarm_sim.core.reward import EpisodeMetrics, RewardParams


@dataclass(frozen=True)
class LoopParams:
    """Parameters of the per-drone loop; the defaults are those of the nodes."""

    ctrl_max_speed: float = 1.5      # [m/s] controller node's max_speed
    pid_max_speed: float = 2.0       # [m/s] PID node's max_speed
    setpoint_timeout_s: float = 0.5  # [s] PID node's setpoint_timeout_s
    #: One policy call for all drones per controller tick (pipeline.SwarmPipeline) and one
    #: vectorised PID (pid.VelocityPid) per PID step, instead of one of each per drone as the
    #: nodes make them: several times faster, equal to the per-drone loop to float rounding.
    batched: bool = False


@dataclass
class EpisodeResult:
    """Trajectories and metrics of one episode."""

    t: np.ndarray           # (T,) [s]
    position: np.ndarray    # (T, N, 3) [m]
    velocity: np.ndarray    # (T, N, 3) [m/s]
    metrics: dict           # the metric keys of summary.json
    contacts: list = field(default_factory=list)   # physics.ContactEvent of the episode
    contact_log: list = field(default_factory=list)  # [time_s, [drone ids]] of each collision
    wall_time_s: float = 0.0      # [s] the whole call, building the physics world included
    flight_time_s: float = 0.0    # [s] the flight loop alone (tick after tick)
    legs: list | None = None   # a mission's per-leg results (MissionRunner.results)


def fly(scenario, policy, spec, reward=None, loop=None, dead_controllers=(), mission=None):
    """Fly one episode of ``scenario`` with ``policy`` on every drone; return EpisodeResult.

    This is the in-process flight of ``swarm_up --transport inproc``, the experiments, DAgger
    and the benchmarks. ``scenario`` is the loaded scenario, with the spec's overrides
    (``spec.scenario_overrides()``) or procedural; its seed seeds the relays as the bring-up
    does. ``spec`` (:class:`swarm_sim.core.spec.EpisodeSpec`) gives every relay's noise
    (``spec.noise``), every controller's filter (``spec.perception``) and shield
    (``spec.safety``, None: none). ``reward`` and ``loop`` default to the nodes' parameters;
    ``dead_controllers`` lists drones whose controller never answers (their PID failsafe holds
    position).

    A ``policy`` with a ``see_truth`` method (a labelling policy for privileged imitation,
    :class:`swarm_gnn_controller.training.labelling.LabellingPolicy`) is handed, just before each
    ``command``, the same drone's inputs built from the true state instead of its noisy,
    filtered view (same keyword arguments as ``command``). The flight does not depend on it.

    ``mission`` (legs of :func:`swarm_sim.core.mission.parse_mission`) is flown through a
    :class:`~swarm_sim.core.command.Commander` as the simulator node flies one: the episode
    ends when its last leg does (at the latest after ``mission_time_limit``), and the result's
    ``legs`` hold each leg's outcome. Ground contacts of drones on the ground, taking off or
    landing are no collisions.
    """
    started = time.perf_counter()
    reward = RewardParams() if reward is None else reward
    loop = LoopParams() if loop is None else loop
    sc, perception = scenario, spec.perception
    n = sc.n_drones
    ids = np.arange(n)
    commander = Commander(sc)
    world, version = commander.world, commander.version
    runner = None if mission is None else MissionRunner(mission, commander, sc.ctrl_hz)
    period_ns = 1_000_000_000 // sc.pid_hz
    ctrl_every = sc.pid_steps_per_ctrl
    max_step = round((sc.duration_s if runner is None else mission_time_limit(mission))
                     * sc.pid_hz)
    channels = [NoiseChannel(spec.noise, sc.seed, i) for i in ids]
    pipelines = [DronePipeline(i, policy, perception.filter_sigma, spec.safety,
                               loop.ctrl_max_speed, filter_motion=perception.filter_motion)
                 for i in ids]
    flying = [i for i in ids if i not in dead_controllers]
    swarm = SwarmPipeline([pipelines[i] for i in flying]) if loop.batched and flying else None
    guards = [SetpointGuard(loop.setpoint_timeout_s, loop.pid_max_speed) for _ in ids]
    holds = [PlanHold() for _ in ids]
    pids = (VelocityPid(n, pid_hz=sc.pid_hz) if loop.batched else
            [DronePid(pid_hz=sc.pid_hz) for _ in ids])
    metrics = EpisodeMetrics(reward, ids, world.goal, sc.goal_tolerance,
                             world.obstacle_centres, world.obstacle_radii)
    reward_every = max(1, round(sc.pid_hz / reward.reward_hz))
    positions, velocities, contacts = [], [], []
    with SwarmPhysics.from_scenario(sc) as physics:
        flight_started = time.perf_counter()
        for k in range(max_step + 1):
            state = physics.state()
            t_ns, t_s = k * period_ns, k / sc.pid_hz
            if runner is not None:
                runner.update(t_s, state.position)
            if commander.version != version:   # a command changed the world or the plans
                world, version = commander.world, commander.version
                physics.set_obstacles(commander.obstacles)
                metrics.retarget(world)
                for pipeline in pipelines:
                    pipeline.new_world()
                if swarm is not None:
                    swarm.new_world()
            positions.append(state.position)
            velocities.append(state.velocity)
            metrics.add_state(t_s, state.position, score=k % reward_every == 0)
            if k == max_step or (runner is not None and runner.finished):
                break
            if k % ctrl_every == 0:
                # Handed to a labelling policy's see_truth; the flight does not depend on it.
                truth = Observation(state.position, state.velocity, world.goal,
                                    world.obstacle_centres)
                # Every relay observes (its noise stream advances) even for a dead controller.
                seen = [channels[i].observe(ids, state.position, state.velocity, world.goal,
                                            world.obstacle_centres) for i in ids]
                owns = np.c_[state.position[:, :2], state.velocity[:, :2]]
                if swarm is not None:
                    commands = swarm.step(k / sc.pid_hz, owns[flying], ids,
                                          [seen[i] for i in flying], world.obstacle_radii,
                                          truth=truth)
                else:
                    commands = [pipelines[i].step(k / sc.pid_hz, owns[i], ids, seen[i],
                                                  world.obstacle_radii, truth=truth)
                                for i in flying]
                for i, v in zip(flying, commands, strict=True):
                    guards[i].set(t_ns, v)
            plans = commander.plans
            steers, on = plans.steers(t_s), plans.motors_on(t_s)
            altitude = plans.altitude(t_s)
            targets = [holds[i].target(steers[i], guards[i].target(t_ns, state.position[i, :2]),
                                       state.position[i, :2])   # taking off, landing: hold
                       for i in ids]
            if loop.batched:
                pids.reset(~on)
                rpm = pids.compute(state, np.array(targets), altitude)
            else:
                rpm = np.empty((n, 4))
                position, quaternion, velocity = (a.tolist() for a in (
                    state.position, state.quaternion, state.velocity))
                for i in ids:   # one drone at a time, as the PID nodes do
                    if not on[i]:
                        pids[i].reset()
                    rpm[i] = pids[i].compute(position[i], quaternion[i], velocity[i],
                                             targets[i], float(altitude[i]))
            rpm[~on] = 0.0
            t_next = (k + 1) / sc.pid_hz
            for event in physics.step(rpm, sc.physics_steps_per_pid):
                if not counts_as_contact(plans, t_next, event.kind, event.a):
                    continue
                contacts.append(event)
                other = event.b if event.kind == DRONE_DRONE else None
                metrics.add_collision(t_next, event.a, other)
                if runner is not None:
                    runner.add_contacts(1)
        flight_time_s = time.perf_counter() - flight_started
    return EpisodeResult(
        t=np.arange(len(positions)) / sc.pid_hz, position=np.array(positions),
        velocity=np.array(velocities), metrics=metrics.summary(), contacts=contacts,
        contact_log=metrics.contacts, wall_time_s=time.perf_counter() - started,
        flight_time_s=flight_time_s,
        legs=None if runner is None else runner.results)
