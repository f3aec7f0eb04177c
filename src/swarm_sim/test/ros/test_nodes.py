"""The simulator, PID and relay nodes over rclpy: lockstep, failsafes, events, bad input."""

import subprocess
import sys

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from swarm_testing import spin_until, write_scenario

from swarm_msgs.msg import SwarmEvent, SwarmState
from swarm_sim.ros import qos
from swarm_sim.ros.nodes.noise_relay_node import NoiseRelayNode
from swarm_sim.ros.nodes.pid_node import PidNode
from swarm_sim.ros.nodes.sim_node import SimNode
from swarm_sim.ros.params import ConfigError


THREE = [[-1.0, 1.0], [-1.0, 0.5], [-1.0, 0.0]]


def fly(ros_context, executor, scenario, pid_ids=(0, 1, 2), kill_pid_at=None, setpoints=None):
    """Compose a sim and PID nodes, fly to the end; return (sim, recorded states, events)."""
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value=scenario), Parameter('startup_timeout_s', value=2.0),
        Parameter('ready_roles', value='pid')])
    pids = {i: PidNode(context=ros_context, namespace=f'/drone{i}', parameter_overrides=[
        Parameter('wait_for_controller', value=False)]) for i in pid_ids}
    probe = rclpy.create_node('probe', context=ros_context)
    states, events = {}, []
    probe.create_subscription(SwarmState, '/swarm/states',
                              lambda m: states.setdefault(m.step, np.array(m.positions)),
                              qos.LOCKSTEP_STATE)
    probe.create_subscription(SwarmEvent, '/swarm/events', events.append, qos.EVENTS)
    publishers = {i: probe.create_publisher(TwistStamped, f'/drone{i}/cmd_vel', qos.COMMAND)
                  for i in (setpoints or {})}
    for node in (sim, *pids.values(), probe):
        executor.add_node(node)

    def step():
        if kill_pid_at is not None and sim.step >= kill_pid_at[1] and kill_pid_at[0] in pids:
            node = pids.pop(kill_pid_at[0])
            executor.remove_node(node)
            node.destroy_node()
        for i, velocity in (setpoints or {}).items():
            msg = TwistStamped()
            t = sim.step * 25_000_000
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            msg.twist.linear.x, msg.twist.linear.y = velocity
            publishers[i].publish(msg)
        return sim.finished

    assert spin_until(executor, step, timeout_s=120.0)
    spin_until(executor, lambda: False, timeout_s=0.2)
    for node in (*pids.values(), probe):
        executor.remove_node(node)
        node.destroy_node()
    executor.remove_node(sim)
    return sim, states, events


def test_lockstep_hover_is_bit_identical_run_after_run(ros_context, executor, tmp_path):
    scenario = write_scenario(tmp_path, THREE)
    runs = []
    for _ in range(2):
        sim, states, _ = fly(ros_context, executor, scenario)
        assert sorted(states) == list(range(81))
        runs.append(np.array([states[k] for k in range(81)]).reshape(81, 3, 3))
        assert sim.late_inputs.sum() == 0
        sim.destroy_node()
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_allclose(runs[0][-1, :, 2], 0.5, atol=0.01)   # hovering at 0.5 m


def test_killed_pid_is_reported_late_and_the_others_keep_flying(ros_context, executor,
                                                               tmp_path):
    scenario = write_scenario(tmp_path, THREE, duration=3.0)
    sim, states, events = fly(ros_context, executor, scenario, kill_pid_at=(2, 40))
    late = [e.drone_id for e in events if e.kind == SwarmEvent.LATE_INPUT]
    assert set(late) == {2} and sim.late_inputs[2] >= 40
    final = states[max(states)].reshape(3, 3)
    np.testing.assert_allclose(final[:2, 2], 0.5, atol=0.01)     # the others hover on
    assert final[2, 2] < 0.1                                      # rotors stopped: it fell
    sim.destroy_node()


def test_collisions_are_events_with_ids_once_per_contact(ros_context, executor, tmp_path):
    scenario = write_scenario(tmp_path, [[0.0, 0.0], [0.6, 0.0]], duration=3.0)
    sim, _, events = fly(ros_context, executor, scenario, pid_ids=(0, 1),
                         setpoints={0: (0.5, 0.0), 1: (-0.5, 0.0)})
    contacts = [(e.kind, e.drone_id, e.other_id) for e in events
                if e.kind == SwarmEvent.COLLISION_DRONE_DRONE]
    assert contacts == [(SwarmEvent.COLLISION_DRONE_DRONE, 0, 1)]
    sim.destroy_node()


def test_pid_rejects_absurd_setpoints_and_hovers_without_one(ros_context, executor, tmp_path):
    scenario = write_scenario(tmp_path, [[0.0, 0.0]], duration=2.0)
    sim, states, _ = fly(ros_context, executor, scenario, pid_ids=(0,),
                         setpoints={0: (float('nan'), 0.0)})
    final = states[max(states)].reshape(1, 3)
    np.testing.assert_allclose(final[0], [0.0, 0.0, 0.5], atol=0.02)
    sim.destroy_node()


def test_relay_at_zero_noise_is_an_exact_pass_through_and_noise_is_per_receiver(
        ros_context, executor, tmp_path):
    scenario = write_scenario(tmp_path, THREE)
    relays = [NoiseRelayNode(context=ros_context, namespace=f'/drone{i}', parameter_overrides=[
        Parameter('position_sigma', value=0.2 * i)]) for i in range(2)]
    probe = rclpy.create_node('relay_probe', context=ros_context)
    seen = {0: {}, 1: {}}
    for i in range(2):
        probe.create_subscription(
            SwarmState, f'/drone{i}/observed_states',
            lambda m, i=i: seen[i].setdefault(m.step, np.array(m.positions)), qos.LOCKSTEP_STATE)
    for node in (*relays, probe):
        executor.add_node(node)
    _, states, _ = fly(ros_context, executor, scenario)
    assert sorted(seen[0]) == list(range(0, 81, 8))       # one publication per controller tick
    for k, observed in seen[0].items():
        np.testing.assert_array_equal(observed, states[k])
    noisy = np.array([seen[1][k] - states[k] for k in seen[1]]).reshape(-1, 3, 3)
    assert np.all(noisy[:, 1] == 0.0)                      # drone 1 sees itself exactly
    assert noisy[:, [0, 2]].std() > 0.1
    for node in (*relays, probe):
        executor.remove_node(node)
        node.destroy_node()


def test_relay_rejects_invalid_noise_at_run_time(ros_context):
    relay = NoiseRelayNode(context=ros_context, namespace='/drone3')
    result = relay.set_parameters([Parameter('dropout', value=1.5)])[0]
    assert not result.successful
    assert relay.set_parameters([Parameter('dropout', value=0.25)])[0].successful
    assert relay.channel.params.dropout == 0.25
    relay.destroy_node()


@pytest.mark.parametrize('starts, extra, message', [
    ([[0.0, 0.0], [0.05, 0.0]], {}, 'start'),
    (THREE, {'pid_hz': 48}, 'divide'),
    (THREE, {'colour': 'red'}, 'colour'),
])
def test_bad_scenarios_are_config_errors(ros_context, tmp_path, starts, extra, message):
    scenario = write_scenario(tmp_path, starts, **extra)
    with pytest.raises(ConfigError, match=message):
        SimNode(context=ros_context, parameter_overrides=[Parameter('scenario', value=scenario)])


def test_sim_node_bad_scenario_is_one_line_and_exit_2(tmp_path):
    result = subprocess.run(
        [sys.executable, '-m', 'swarm_sim.ros.nodes.sim_node', '--ros-args', '-p',
         f'scenario:={tmp_path / "missing.yaml"}'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and 'not found' in errors[0], result.stderr


def test_pid_node_outside_a_drone_namespace_is_a_config_error(ros_context):
    with pytest.raises(ConfigError, match='namespace'):
        PidNode(context=ros_context)


def test_reset_service_restarts_the_episode_identically(ros_context, executor, tmp_path):
    from swarm_msgs.srv import ResetEpisode

    scenario = write_scenario(tmp_path, [[0.0, 0.0], [0.6, 0.0]], duration=1.0)
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value=scenario), Parameter('startup_timeout_s', value=2.0)])
    # The PIDs climb from the start altitude 0.5 m to 0.8 m: integrators and held positions
    # have state a reset must clear for the second run to repeat the first exactly.
    pids = [PidNode(context=ros_context, namespace=f'/drone{i}', parameter_overrides=[
        Parameter('wait_for_controller', value=False), Parameter('altitude', value=0.8)])
        for i in range(2)]
    probe = rclpy.create_node('reset_probe', context=ros_context)
    runs = [{}]
    probe.create_subscription(SwarmState, '/swarm/states',
                              lambda m: runs[-1].setdefault(m.step, np.array(m.positions)),
                              qos.LOCKSTEP_STATE)
    client = probe.create_client(ResetEpisode, '/swarm/reset')
    for node in (sim, *pids, probe):
        executor.add_node(node)

    def episode_done():
        return sim.finished and len(runs[-1]) == 41

    assert spin_until(executor, episode_done, timeout_s=60.0)
    bad = client.call_async(ResetEpisode.Request(n_drones=3))
    assert spin_until(executor, bad.done, timeout_s=10.0) and not bad.result().success
    runs.append({})
    good = client.call_async(ResetEpisode.Request(seed=-1))
    assert spin_until(executor, good.done, timeout_s=10.0) and good.result().success
    assert spin_until(executor, episode_done, timeout_s=60.0)
    first, second = (np.array([run[k] for k in range(41)]).reshape(41, 2, 3) for run in runs)
    assert first[-1, :, 2].min() > 0.6                  # they climbed
    np.testing.assert_array_equal(first, second)        # and the reset run is the same
    for node in (*pids, probe, sim):
        executor.remove_node(node)
        node.destroy_node()


def test_realtime_pid_waits_briefly_for_a_sending_controllers_tick_setpoint(ros_context,
                                                                            executor):
    """Real time: on a tick the PID answers with that tick's setpoint, not one PID period late.

    It waits for it only while the controller sends (it sent the previous tick's) and at most
    ``realtime_cmd_wait_s`` (1 s here, so that the test does not race the wait).
    """
    from nav_msgs.msg import Odometry

    from swarm_msgs.msg import MotorCommand

    pid = PidNode(context=ros_context, namespace='/drone0', parameter_overrides=[
        Parameter('clock', value='realtime'), Parameter('realtime_cmd_wait_s', value=1.0),
        Parameter('altitude', value=0.5)])
    probe = rclpy.create_node('rt_probe', context=ros_context)
    odom_pub = probe.create_publisher(Odometry, '/drone0/odom', qos.state_qos('realtime'))
    cmd_pub = probe.create_publisher(TwistStamped, '/drone0/cmd_vel', qos.COMMAND)
    answers = {}
    probe.create_subscription(MotorCommand, '/drone0/motor_rpm',
                              lambda m: answers.setdefault(m.step, np.array(m.rpm)),
                              qos.COMMAND)
    for node in (pid, probe):
        executor.add_node(node)
    assert spin_until(executor, lambda: pid.count_publishers('/drone0/odom') > 0
                      and pid.count_publishers('/drone0/cmd_vel') > 0
                      and probe.count_publishers('/drone0/motor_rpm') > 0)

    def stamp(msg, step):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step * 25_000_000,
                                                                1_000_000_000)
        return msg

    def odom(step):
        msg = stamp(Odometry(), step)
        msg.pose.pose.position.z = 0.5
        msg.pose.pose.orientation.w = 1.0
        odom_pub.publish(msg)

    def cmd(step, vx):
        msg = stamp(TwistStamped(), step)
        msg.twist.linear.x = vx
        cmd_pub.publish(msg)

    def answered(step, within_s):
        return spin_until(executor, lambda: step in answers, timeout_s=within_s)

    odom(0)                          # step 0, the start: the PID waits for the controller
    assert not answered(0, 0.3)      # (the simulator starts the wall clock once it answered)
    cmd(0, 0.0)
    assert answered(0, 5.0)
    for step in range(1, 8):         # ticks every 8 steps (5 Hz)
        odom(step)
        assert answered(step, 5.0)
    odom(8)                          # a tick, and the controller sent tick 0's: the PID waits
    assert not answered(8, 0.3)
    cmd(8, 1.0)
    assert answered(8, 5.0)
    assert pid.guard.setpoint[0] == 200_000_000   # answered with tick 8's setpoint
    for step in range(9, 16):
        odom(step)
        assert answered(step, 5.0)
    odom(16)                         # the controller says nothing: the wait ends on its own
    assert answered(16, 5.0)
    assert pid.health.counters['setpoints waited for in vain'] == 1
    for step in range(17, 25):       # a silent controller is not waited for on the next tick
        odom(step)
        assert answered(step, 0.3 if step == 24 else 5.0)
    for node in (pid, probe):
        executor.remove_node(node)
        node.destroy_node()


def test_realtime_episode_starts_its_clock_once_every_drone_answered_step_0(
        ros_context, executor, tmp_path):
    """Step 0 is re-sent, and real time waits, until the last drone's command came back.

    Drone 2's ``motor_rpm`` has a publisher that says nothing yet (a PID whose commands do not
    reach the simulator while discovery goes on); started anyway, its rotors would stop after
    ``motor_timeout_s``.
    """
    from nav_msgs.msg import Odometry

    from swarm_msgs.msg import MotorCommand

    scenario = write_scenario(tmp_path, THREE, clock='realtime')
    sim = SimNode(context=ros_context, parameter_overrides=[   # no NodeReady: a bare graph
        Parameter('scenario', value=scenario), Parameter('resend_s', value=0.1),
        Parameter('ready_roles', value='')])
    pids = [PidNode(context=ros_context, namespace=f'/drone{i}', parameter_overrides=[
        Parameter('clock', value='realtime'), Parameter('wait_for_controller', value=False)])
        for i in (0, 1)]
    probe = rclpy.create_node('start_probe', context=ros_context)
    silent_pid = probe.create_publisher(MotorCommand, '/drone2/motor_rpm', qos.COMMAND)
    probe.create_subscription(Odometry, '/drone2/odom', lambda m: None,
                              qos.state_qos('realtime'))
    sent, alive = [], []

    def on_state(m):
        sent.append(m.step)
        alive.append([bool(f & SwarmState.FLAG_ALIVE) for f in m.flags[:2]])
    probe.create_subscription(SwarmState, '/swarm/states', on_state, qos.state_qos('realtime'))
    for node in (sim, *pids, probe):
        executor.add_node(node)
    assert spin_until(executor, lambda: sim._started, timeout_s=10.0)
    spin_until(executor, lambda: False, timeout_s=1.0)
    assert sim.step == 0 and sent.count(0) >= 5     # re-sent every 0.1 s, not advanced
    hover = MotorCommand(drone_id=2, step=0, rpm=list(sim.physics.rpm[2]))
    silent_pid.publish(hover)
    # Causality, not pace: the PIDs answer the states real time now sends, and drones 0 and 1
    # never lost their rotors. How many steps behind the PIDs run is a wall-clock statistic
    # (a loaded CI machine had them 2 steps behind at step 20), not this test's claim.
    assert spin_until(executor, lambda: sim.step >= 20 and min(sim.last_command_step[:2]) >= 19,
                      timeout_s=10.0)
    assert all(all(a) for a in alive)
    for node in (*pids, probe, sim):
        executor.remove_node(node)
        node.destroy_node()


def test_realtime_relay_passes_on_a_re_sent_state(ros_context, executor):
    """Real time: the relay sends the first state of a tick period, and that state again when
    the simulator re-sends it (step 0 of the start), else a controller that missed it (best
    effort, discovery) has nothing to answer step 0 with."""
    from swarm_testing import sample_world

    from swarm_msgs.msg import World
    from swarm_sim.ros.codec import fill_swarm_state, fill_world

    relay = NoiseRelayNode(context=ros_context, namespace='/drone0', parameter_overrides=[
        Parameter('clock', value='realtime')])
    probe = rclpy.create_node('relay_rt_probe', context=ros_context)
    world_pub = probe.create_publisher(World, '/swarm/world', qos.LATCHED)
    states_pub = probe.create_publisher(SwarmState, '/swarm/states', qos.state_qos('realtime'))
    seen = []
    probe.create_subscription(SwarmState, '/drone0/observed_states',
                              lambda m: seen.append(m.step), qos.state_qos('realtime'))
    for node in (relay, probe):
        executor.add_node(node)
    world_pub.publish(fill_world(World(), 0.0, sample_world()))
    assert spin_until(executor, lambda: bool(relay._worlds)
                      and probe.count_subscribers('/swarm/states') > 0
                      and probe.count_publishers('/drone0/observed_states') > 0)

    def state(step):
        ids, zeros = np.arange(3), np.zeros((3, 3))
        states_pub.publish(fill_swarm_state(SwarmState(), step, step * 0.025, ids, zeros, zeros,
                                            np.full(3, SwarmState.FLAG_ALIVE)))
        spin_until(executor, lambda: False, timeout_s=0.2)

    for step in (0, 0, 0, 1, 2, 8, 8, 9):
        state(step)
    assert seen == [0, 0, 0, 8, 8]   # steps 1, 2 and 9 are inside a tick period already sent
    for node in (relay, probe):
        executor.remove_node(node)
        node.destroy_node()


def test_lockstep_pid_takes_a_late_copy_of_tick_0s_setpoint_for_a_copy(ros_context, executor):
    """A copy of tick 0's cmd_vel after later steps is no new episode: the PID is not reset.

    The controller re-sends its tick-0 setpoint for each re-sent state 0 of the start-up
    handshake; one process per node, a copy can arrive after the PID answered step 1.
    """
    from nav_msgs.msg import Odometry

    from swarm_msgs.msg import MotorCommand

    pids = [PidNode(context=ros_context, namespace=f'/drone{i}', parameter_overrides=[
        Parameter('altitude', value=0.5)]) for i in range(2)]
    probe = rclpy.create_node('copy_probe', context=ros_context)
    odom_pubs = [probe.create_publisher(Odometry, f'/drone{i}/odom', qos.LOCKSTEP_STATE)
                 for i in range(2)]
    cmd_pubs = [probe.create_publisher(TwistStamped, f'/drone{i}/cmd_vel', qos.COMMAND)
                for i in range(2)]
    answers = [{}, {}]
    for i in range(2):
        probe.create_subscription(MotorCommand, f'/drone{i}/motor_rpm',
                                  lambda m, i=i: answers[i].setdefault(m.step, list(m.rpm)),
                                  qos.COMMAND)
    for node in (*pids, probe):
        executor.add_node(node)
    assert spin_until(executor, lambda: all(
        pid.count_publishers(pid.resolve_topic_name('odom')) > 0
        and pid.count_publishers(pid.resolve_topic_name('cmd_vel')) > 0
        and probe.count_publishers(f'/drone{i}/motor_rpm') > 0 for i, pid in enumerate(pids)))

    def stamp(msg, step):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step * 25_000_000,
                                                                1_000_000_000)
        return msg

    def odom(step):
        msg = stamp(Odometry(), step)
        msg.pose.pose.position.z = 0.5 + 1e-5 * step * step   # climbing a little: the
        msg.twist.twist.linear.z = 1e-3 * step                # integrators have state
        msg.pose.pose.orientation.w = 1.0
        for pub in odom_pubs:
            pub.publish(msg)

    def cmd(i, step):
        msg = stamp(TwistStamped(), step)
        msg.twist.linear.x, msg.twist.linear.y = 0.3, 0.2
        cmd_pubs[i].publish(msg)

    def answered(step):
        return spin_until(executor, lambda: all(step in a for a in answers), timeout_s=5.0)

    odom(0)
    for i in range(2):
        cmd(i, 0)
    assert answered(0)
    odom(1)
    assert answered(1)
    cmd(0, 0)                        # drone 0's PID gets a late copy of tick 0's setpoint
    spin_until(executor, lambda: False, timeout_s=0.3)
    for step in range(2, 6):
        odom(step)
        assert answered(step)
    assert answers[0] == answers[1]  # bit for bit: the copy changed nothing
    for node in (*pids, probe):
        executor.remove_node(node)
        node.destroy_node()


def test_step_0_waits_for_every_drones_ready_pid_and_the_summary_of_who_was_last(
        ros_context, executor, tmp_path):
    """No state goes out while a drone's PID has not announced itself on /swarm/ready."""
    scenario = write_scenario(tmp_path, THREE)
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value=scenario), Parameter('ready_roles', value='pid'),
        Parameter('startup_timeout_s', value=60.0)])
    probe = rclpy.create_node('ready_probe', context=ros_context)
    sent, flags = [], {}
    probe.create_subscription(
        SwarmState, '/swarm/states',
        lambda m: (sent.append(m.step), flags.setdefault(m.step, bytes(m.flags))),
        qos.LOCKSTEP_STATE)
    params = [Parameter('wait_for_controller', value=False)]
    pids = [PidNode(context=ros_context, namespace=f'/drone{i}', parameter_overrides=params)
            for i in (0, 1)]
    for node in (sim, probe, *pids):
        executor.add_node(node)
    assert spin_until(executor, lambda: all(p.ready.ready for p in pids), timeout_s=10.0)
    spin_until(executor, lambda: False, timeout_s=1.5)
    assert not sim._started and sent == [] and sim.roster.missing() == [('pid', 2)]
    last = PidNode(context=ros_context, namespace='/drone2', parameter_overrides=params)
    executor.add_node(last)
    assert spin_until(executor, lambda: sim.step >= 10, timeout_s=20.0)
    assert sim.roster.all_ready() and sim.roster.last(1)[0][0] == ('pid', 2)
    assert sent[0] == 0
    # PIDs flown without a controller hold position on their failsafe, and the states say so.
    assert spin_until(executor, lambda: 5 in flags, timeout_s=5.0)
    assert all(f & SwarmState.FLAG_FAILSAFE for f in flags[5]) and flags[0] == bytes([1] * 3)
    for node in (*pids, last, probe, sim):
        executor.remove_node(node)
        node.destroy_node()
