"""The whole swarm through the real ROS 2 graph: bring-up, both controllers, faults, bad input.

Each flight is the thesis's deployment scenario (5 drones, lockstep, 12 s) started with
``ros2 run swarm_sim swarm_up`` exactly as a user would, in a subprocess.
"""

import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import threading
import time

from fault_flights import pgrep  # tests/fault_flights.py
import numpy as np
import pytest
from sim_clock import SimClock  # tests/sim_clock.py
import yaml


GOAL = np.array([3.0, 3.0])


def swarm_up(out, *args, timeout=600):
    """Run swarm_up into ``out``; return (completed process, summary or None, states or None)."""
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet',
               '--output', str(out), *args]
    result = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    summary_path = Path(out) / 'summary.json'
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    states = dict(np.load(Path(out) / 'states.npz')) if summary else None
    return result, summary, states


def assert_reached_goal_safely(result, summary, states):
    assert result.returncode == 0, result.stderr[-3000:]
    final = states['position'][-1, :, :2]
    assert np.linalg.norm(final.mean(axis=0) - GOAL) <= 0.3, final
    assert np.all(np.linalg.norm(final - GOAL, axis=1) <= 0.75), final
    assert summary['collisions'] == 0
    assert summary['drones_at_goal'] == 5
    assert summary['late_inputs'] == 0
    assert summary['missing_states'] == 0 and summary['completed']
    assert states['position'].shape == (481, 5, 3)


@pytest.fixture(scope='module')
def flights(tmp_path_factory):
    """The four flights of the acceptance: {gnn, boids} x {process per node, composed}."""
    runs = {}
    for controller in ('gnn', 'boids'):
        for mode in ('processes', 'composed'):
            out = tmp_path_factory.mktemp(f'{controller}_{mode}')
            extra = ['--compose'] if mode == 'composed' else []
            runs[controller, mode] = swarm_up(out, '--scenario', 'deployment', '--controller',
                                              controller, *extra)
    return runs


@pytest.mark.xdist_group('graph_flights')   # one worker flies the four flights once
@pytest.mark.parametrize('controller', ['gnn', 'boids'])
@pytest.mark.parametrize('mode', ['processes', 'composed'])
def test_swarm_reaches_the_goal_without_collisions(flights, controller, mode):
    assert_reached_goal_safely(*flights[controller, mode])


@pytest.mark.xdist_group('graph_flights')   # one worker flies the four flights once
@pytest.mark.parametrize('controller', ['gnn', 'boids'])
def test_lockstep_is_deterministic_and_matches_the_in_process_runner(flights, controller,
                                                                     tmp_path):
    _, composed, composed_states = flights[controller, 'composed']
    _, processes, process_states = flights[controller, 'processes']
    result, inproc, inproc_states = swarm_up(tmp_path, '--controller', controller,
                                             '--transport', 'inproc')
    assert result.returncode == 0, result.stderr
    # Lockstep is bit-identical however it runs: same cores, same order of operations, every
    # input keyed on its stamp. (One process per node once drifted in about one run in ten
    # under load: a late copy of a controller's tick-0 setpoint reset a PID mid-flight.)
    np.testing.assert_array_equal(composed_states['position'], inproc_states['position'])
    assert composed['episode_reward'] == inproc['episode_reward']
    np.testing.assert_array_equal(process_states['position'], composed_states['position'])
    assert processes['episode_reward'] == composed['episode_reward']
    # --batched (one policy call and one vectorised PID for the swarm a step) flies the same
    # episode to float rounding: the same contacts and arrivals, positions within 1 mm.
    result, batched, batched_states = swarm_up(tmp_path / 'batched', '--controller', controller,
                                               '--transport', 'inproc', '--batched')
    assert result.returncode == 0, result.stderr
    assert batched['batched'] is True and inproc['batched'] is False
    assert inproc['goal_tolerance_m'] == 0.75 and inproc['goal_tolerance_auto'] is True
    np.testing.assert_allclose(batched_states['position'], inproc_states['position'], rtol=0,
                               atol=1e-3)
    assert (batched['collisions'], batched['drones_at_goal']) == \
        (inproc['collisions'], inproc['drones_at_goal'])


@pytest.mark.xdist_group('graph_flights')   # beside the four flights it is compared with
def test_a_process_per_drone_flies_the_episode_of_a_process_per_node(flights, tmp_path):
    """``--per-drone``: each drone's relay, controller and PID in one process of its own."""
    result, summary, states = swarm_up(tmp_path, '--per-drone')
    assert_reached_goal_safely(result, summary, states)
    assert summary['process_per_drone'] is True and summary['composed'] is False
    logs = sorted(p.name for p in (tmp_path / 'logs').glob('*.log'))
    assert [name for name in logs if name.startswith('drone')] == \
        [f'drone{i}_stack.log' for i in range(5)], logs
    _, processes, process_states = flights['gnn', 'processes']
    np.testing.assert_array_equal(states['position'], process_states['position'])
    assert summary['episode_reward'] == processes['episode_reward']


@pytest.mark.parametrize('offset', [0, 1, 2])
def test_default_gnn_flies_generated_scenarios_without_contact(tmp_path, offset):
    """The default controller on procedural scenarios of the ``test`` seed range (no training
    run or choice used these seeds), through the composed graph in lockstep."""
    from swarm_sim.core.procedural import generate_scenario, seed_range

    seed, = seed_range('test', 1, offset)
    scenario = generate_scenario(seed)
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(scenario.to_dict()))
    result, summary, states = swarm_up(tmp_path / 'run', '--scenario', str(path), '--compose',
                                       '--controller', 'gnn')
    assert result.returncode == 0, result.stderr[-3000:]
    assert summary['completed'] and summary['late_inputs'] == 0
    assert summary['collisions'] == 0, (seed, summary['per_drone'])
    final = states['position'][-1, :, :2]
    assert np.all(np.linalg.norm(final - scenario.goal, axis=1) <= scenario.goal_tolerance)
    assert summary['drones_at_goal'] == scenario.n_drones


@pytest.mark.xdist_group('graph_flights')   # one worker flies the four flights once
def test_run_folder_has_the_documented_summary_keys(flights):
    from swarm_sim.tools.run_output import SUMMARY_KEYS

    _, summary, _ = flights['gnn', 'composed']
    assert set(SUMMARY_KEYS) <= set(summary)
    assert summary['transport'] == 'ros' and summary['composed'] is True
    assert len(summary['per_drone']) == 5 and len(summary['final_goal_distance_m']) == 5


@pytest.mark.serial   # its step waits out a dead controller on the wall clock
def test_killed_controller_hovers_and_the_others_fly_on(tmp_path):
    out = tmp_path / 'run'
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--output',
               str(out), '--controller', 'boids']
    victim = 'boids_controller --ros-args -r __ns:=/drone4 '
    with SimClock() as clock:   # following /clock from before the swarm starts
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   text=True)
        try:
            # Killed at 3 s of sim time: the in-process runner with drone 4's controller dead
            # from t on (Boids) has no contact and the others within 0.75 m of the goal for t
            # in 1.5..6 s, but a contact at 1 s and a drone 0.8-0.9 m out at 7.5 and 9.5 s.
            # (A kill on the wall clock landed anywhere in the episode: 1 run in 4 failed.)
            # Found first, killed with one system call: pkill's scan of /proc took up to 2 s
            # of lockstep sim time on a loaded machine.
            assert clock.wait_for(0.2), 'the simulator never started flying'
            found = pgrep(victim)   # of this run's ROS_DOMAIN_ID only
            assert found, 'the controller of drone 4 was never found to kill'
            assert clock.wait_for(3.0), 'the simulator never reached 3 s'
            os.kill(found[0], signal.SIGKILL)
            killed_by = clock.now
            stdout, stderr = process.communicate(timeout=600)
        finally:
            if process.poll() is None:
                process.kill()
    assert killed_by < 6.0, f'the kill landed at {killed_by:.2f} s of sim time, not 3 s'
    assert 'node /drone4/controller died' in stderr
    summary = json.loads((out / 'summary.json').read_text())
    # The episode ran to its end, but drone 4 flew on its PID's failsafe: the run fails loudly
    # (exit 1, one line), naming the drone and for how long, and no other drone.
    assert process.returncode == 1, stderr
    assert "1 drone(s) flew on its PID's failsafe, without its controller (4: " in stderr, stderr
    assert not summary['completed'] and summary['sim_time_s'] == 12.0
    failsafe = summary['failsafe_s_per_drone']
    assert failsafe[:4] == [0.0] * 4 and failsafe[4] > 5.0, failsafe
    states = np.load(out / 'states.npz')['position']
    assert [d['node'] for d in summary['node_deaths']] == ['/drone4/controller']
    # The death is dated by the simulator's clock: not before the kill (CI once saw 0.0 s, the
    # step of the bring-up's recorded states, which lagged the simulator by 3 s of sim time).
    assert 3.0 <= summary['node_deaths'][0]['sim_time_s'] <= killed_by + 2.0, \
        (summary['node_deaths'], killed_by)
    died_at = round(summary['node_deaths'][0]['sim_time_s'] * 40)
    print(f'killed by {killed_by:.3f} s of sim time; death dated {died_at / 40:.3f} s')
    # Drone 4 holds position (PID failsafe) at its altitude from shortly after the death...
    after = states[died_at + 40:, 4]
    assert np.ptp(after[:, 0]) < 0.15 and np.ptp(after[:, 1]) < 0.15
    assert np.all(np.abs(after[:, 2] - 0.5) < 0.05)
    # ... while the other four reach the goal without collisions.
    final = states[-1, :4, :2]
    assert np.all(np.linalg.norm(final - GOAL, axis=1) <= 0.75)
    assert summary['collisions'] == 0


@pytest.mark.serial   # it sets its own load
def test_twelve_drones_one_process_per_node_beside_a_busy_process_all_fly_as_composed(tmp_path):
    """N = 12, one process per node (39 participants: past rmw LOCALHOST's 32 peer ports) and a
    busy process on one of the 2 cores: every drone's flight stack is ready before step 0,
    every drone flies on its controller, and lockstep gives the composed flight bit for bit."""
    args = ('--drones', '12', '--duration', '4', '--controller', 'gnn')
    hog = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        result, processes, process_states = swarm_up(tmp_path / 'processes', *args)
    finally:
        hog.kill()
        hog.wait()
    assert result.returncode == 0, result.stderr[-3000:]
    assert processes['completed'] and processes['startup']['not_ready'] == []
    assert processes['startup']['ready_s'] <= processes['start_wait_s']
    assert processes['failsafe_s_per_drone'] == [0.0] * 12
    assert processes['late_setpoint_s_per_drone'] == [0.0] * 12
    assert processes['late_inputs'] == 0 and processes['missing_states'] == 0
    moved = np.linalg.norm(process_states['position'][-1, :, :2]
                           - process_states['position'][0, :, :2], axis=1)
    assert np.all(moved > 1.0), moved   # every drone flew (none hovered at its start)
    result, composed, composed_states = swarm_up(tmp_path / 'composed', *args, '--compose')
    assert result.returncode == 0, result.stderr[-3000:]
    np.testing.assert_array_equal(process_states['position'], composed_states['position'])
    assert processes['episode_reward'] == composed['episode_reward']
    print(f"start-up {processes['start_wait_s']:.1f} s, last ready "
          f"{processes['startup']['last_ready']}")


def test_a_controller_not_up_within_the_startup_timeout_fails_the_run_before_step_0(tmp_path):
    """Drone 1's controller starts 60 s late: swarm_up flies nothing, names drone 1's stack
    (its relay and PID wait for the controller's topics), exits 1."""
    late = "/drone1/controller=bash -c 'sleep 60; exec \"$@\"' late"
    result, summary, states = swarm_up(tmp_path, '--drones', '2', '--startup-timeout', '12',
                                       '--prefix', late, timeout=120)
    assert result.returncode == 1
    # Drone 1's stack is named; on a slow day drone 0's nodes may still be starting at 12 s too
    # (a wall-clock limit), so they may be named as well: what must hold is that the late ones are.
    stack = ['/drone1/noise_relay', '/drone1/controller', '/drone1/pid']
    line = next((text for text in result.stderr.splitlines() if 'not ready within 12 s' in text),
                '')
    assert '(--startup-timeout): ' in line and 'nothing flew' in line, result.stderr[-3000:]
    assert all(name in line for name in stack), line
    assert not summary['completed'] and set(stack) <= set(summary['startup']['not_ready'])
    assert summary['sim_time_s'] == 0.0 and summary['start_wait_s'] is None


def test_a_node_that_dies_during_start_up_fails_the_run_at_once_naming_it(tmp_path):
    """Drone 1's controller exits at start (its prefix is ``false``): no waiting out the
    start-up limit, one line naming the node, exit 1, nothing flown."""
    result, summary, _ = swarm_up(tmp_path, '--drones', '2', '--prefix',
                                  '/drone1/controller=false', timeout=120)
    # The failure is the death, not the start-up limit (which would say "not ready within").
    assert result.returncode == 1
    assert 'node /drone1/controller died during start-up (exit code 1), before step 0; ' \
        'nothing flew' in result.stderr, result.stderr[-3000:]
    assert not summary['completed'] and summary['sim_time_s'] == 0.0
    assert 'not ready within' not in result.stderr


@pytest.mark.parametrize('args, message', [
    (['--scenario', 'no_such_scenario'], "scenario 'no_such_scenario' not found"),
    (['--model', 'no_such_model'], 'no_such_model'),
    (['--noise', '-0.5'], '--noise -0.5'),
    (['--drones', '100'], '100 drones as one process per node start 302 processes'),
    (['--spec', '/nonexistent/spec.yaml'], '--spec /nonexistent/spec.yaml: cannot read'),
    (['--batched'], '--batched batches the in-process policy calls: add --transport inproc'),
    (['--per-drone', '--compose'], '--per-drone runs a process per drone: drop --compose'),
])
def test_bad_input_is_one_line_and_starts_nothing(tmp_path, args, message):
    out = tmp_path / 'run'
    result, summary, _ = swarm_up(out, *args, timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error:') and message in lines[0], \
        result.stderr
    assert summary is None and not (out / 'logs').exists()


def test_a_run_folders_spec_flies_that_run_again_and_the_flags_given_win(tmp_path):
    """Each run folder has the run's episode spec (swarm_sim.core.spec); ``--spec`` flies it
    again, bit for bit, and a flag given beside it wins over the file."""
    from swarm_sim.core.spec import load_spec

    first, summary, states = swarm_up(tmp_path / 'a', '--transport', 'inproc', '--noise', '0.8',
                                      '--seed', '601', '--duration', '3')
    assert first.returncode == 0, first.stderr[-3000:]
    spec = load_spec(tmp_path / 'a' / 'spec.yaml')
    assert (spec.model, spec.seed, spec.transport) == ('gnn_robust_arrive', 601, 'inproc')
    assert spec.noise.position_sigma == 0.8 and spec.perception.filter_sigma == 0.8
    assert spec.shielded
    again, summary_again, states_again = swarm_up(tmp_path / 'b', '--spec',
                                                  str(tmp_path / 'a' / 'spec.yaml'))
    assert again.returncode == 0, again.stderr[-3000:]
    np.testing.assert_array_equal(states_again['position'], states['position'])
    assert summary_again['episode_reward'] == summary['episode_reward']
    other, summary_other, _ = swarm_up(tmp_path / 'c', '--spec',
                                       str(tmp_path / 'a' / 'spec.yaml'), '--seed', '602',
                                       '--no-shield')
    assert other.returncode == 0, other.stderr[-3000:]
    assert summary_other['seed'] == 602 and summary_other['shield'] is False
    assert summary_other['filter_sigma'] == 0.8 and summary_other['model'] == 'gnn_robust_arrive'
    # Another controller than the file's: its own default model, not the file's.
    boids, summary_boids, _ = swarm_up(tmp_path / 'd', '--spec', str(tmp_path / 'a' / 'spec.yaml'),
                                       '--controller', 'boids', '--duration', '1')
    assert boids.returncode == 0, boids.stderr[-3000:]
    assert summary_boids['controller'] == 'boids' and summary_boids['model'] == 'default'


def test_dry_run_prints_a_command_per_node_and_starts_and_writes_nothing(tmp_path):
    out = tmp_path / 'run'
    result, summary, _ = swarm_up(out, '--dry-run', '--drones', '3', '--prefix',
                                  '/drone0/*=taskset -c 0', '--noise', '0.3', timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    head, *nodes = result.stdout.strip().splitlines()
    # --noise alone: the model trained for noise, filtered at the noise's sigma (issue 29).
    assert head.startswith('deployment: 3 drones, ')
    assert 'gnn (gnn_robust_arrive, shielded)' in head, head
    assert 'noise 0.3, filter sigma 0.3 (cv)' in head, head
    assert len(nodes) == 2 + 3 * 3, nodes   # simulator, metrics; relay, controller, PID each
    drone0 = [n for n in nodes if '__ns:=/drone0 ' in n]
    assert len(drone0) == 3 and all(n.startswith('taskset -c 0 ') for n in drone0), drone0
    assert any('/noise_relay' in n and 'position_sigma:=0.3' in n for n in drone0), drone0
    assert not out.exists() and not pgrep('--ros-args -r __ns:=')


def test_injected_noise_changes_only_that_drones_view(ros_context):
    """A relay's noise set at run time (through `inject`) changes its drone's view only."""
    import rclpy

    from swarm_msgs.msg import SwarmState
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import EpisodeSpec
    from swarm_sim.ros import qos
    from swarm_sim.ros.lifecycle import make_executor
    from swarm_sim.tools.bringup import ComposedGraph, plan_graph

    path = scenario_path('deployment')
    scenario = load_scenario(path, {'clock': 'realtime', 'duration_s': 60.0})
    specs = plan_graph(path, scenario, EpisodeSpec(controller='boids'))
    executor = make_executor('single', context=ros_context)
    graph = ComposedGraph(specs, executor, context=ros_context)
    graph.start()
    probe = rclpy.create_node('probe', context=ros_context)
    executor.add_node(probe)
    truth, seen = {}, {0: {}, 1: {}}
    probe.create_subscription(SwarmState, '/swarm/states',
                              lambda m: truth.__setitem__(m.step, np.array(m.positions)),
                              qos.SENSOR_STATE)
    for i in (0, 1):
        probe.create_subscription(
            SwarmState, f'/drone{i}/observed_states',
            lambda m, i=i: seen[i].__setitem__(m.step, np.array(m.positions)), qos.SENSOR_STATE)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.05)
                                               for _ in iter(stop.is_set, True)])
    spinner.start()
    try:
        def error(i):
            steps = [k for k in seen[i] if k in truth][-5:]
            return max((np.abs(seen[i][k] - truth[k]).max() for k in steps), default=None)

        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (error(0) is None or error(1) is None):
            time.sleep(0.1)
        assert error(0) == 0.0 and error(1) == 0.0   # exact pass-through before injection
        result = subprocess.run([shutil.which('ros2'), 'run', 'swarm_sim', 'inject', '--drone',
                                 '1', '--position-sigma', '0.5'], capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 0, result.stderr
        for i in (0, 1):
            seen[i].clear()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (error(0) is None or error(1) is None):
            time.sleep(0.1)
        assert error(1) > 0.05, 'drone 1 should now see the others through noise'
        assert error(0) == 0.0, "drone 0's view must not change"
        relay = next(n for s, n in graph.nodes.items() if s.label == '/drone1/noise_relay')
        assert relay.get_parameter('position_sigma').value == 0.5
        bad = subprocess.run([shutil.which('ros2'), 'run', 'swarm_sim', 'inject', '--drone',
                              '1', '--position-sigma', '-1'], capture_output=True, text=True,
                             timeout=60)
        assert bad.returncode == 1 and 'refused' in bad.stderr
        assert relay.get_parameter('position_sigma').value == 0.5
    finally:
        stop.set()
        spinner.join(timeout=10)
        graph.stop()
        probe.destroy_node()


def test_process_graph_starts_the_drones_once_the_simulator_is_heard(tmp_path):
    """Process per node: the simulator first, the rest once the caller hears it (or never)."""
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import EpisodeSpec
    from swarm_sim.tools.bringup import plan_graph, ProcessGraph

    path = scenario_path('deployment')
    graph = ProcessGraph(plan_graph(path, load_scenario(path), EpisodeSpec(controller='boids')),
                         tmp_path / 'logs')
    asked = []

    def never_heard():
        asked.append(time.monotonic())
        time.sleep(0.05)
        return False

    try:
        with pytest.raises(TimeoutError, match='simulator was not heard within 1 s'):
            graph.start(never_heard, timeout_s=1.0)
        assert [spec.executable for spec in graph.processes] == ['sim_node']
        assert len(asked) > 5
    finally:
        graph.stop()
    assert all(p.poll() is not None for p in graph.processes.values())


def test_process_graph_stops_a_node_whose_prefix_command_exited_first(tmp_path):
    """A --prefix command can end before its node (it did: /usr/bin/time, at SIGTERM); the
    node is still in its process group, and stop() ends the whole group."""
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import EpisodeSpec
    from swarm_sim.tools.bringup import plan_graph, ProcessGraph

    path = scenario_path('deployment')
    metrics = [s for s in plan_graph(path, load_scenario(path), EpisodeSpec(controller='boids'))
               if s.executable == 'metrics_node']
    graph = ProcessGraph(metrics, tmp_path / 'logs', [('*', ['sh', '-c', '"$@" & exit 0', 'sh'])])
    graph.start()
    leader = graph.processes[metrics[0]]
    leader.wait(timeout=10)   # the prefix is gone at once ...
    os.killpg(leader.pid, 0)  # ... its node is not
    graph.stop()
    with pytest.raises(ProcessLookupError):
        os.killpg(leader.pid, 0)


@pytest.mark.serial   # real time, stopped at 2 s of sim time
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['sigint', 'sigterm'])
def test_ctrl_c_stops_the_swarm_and_keeps_a_complete_run_folder(tmp_path, sig):
    """SIGINT (Ctrl-C) or SIGTERM mid-flight: one error line, exit 1, the run folder kept."""
    out = tmp_path / 'run'
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--output',
               str(out), '--compose', '--record', '--clock', 'realtime', '--controller', 'boids']
    with SimClock() as clock:
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   text=True)
        try:
            assert clock.wait_for(2.0), 'the simulator never reached 2 s'
            process.send_signal(sig)
            _, stderr = process.communicate(timeout=120)
        finally:
            if process.poll() is None:
                process.kill()
    assert process.returncode == 1, stderr
    said = 'Ctrl-C' if sig == signal.SIGINT else 'SIGTERM'
    assert 'Traceback' not in stderr and f'error: interrupted ({said})' in stderr, stderr
    summary = json.loads((out / 'summary.json').read_text())
    # Stopped mid-flight: after 2 s of /clock, less the steps the bring-up's recorder lagged.
    assert not summary['completed'] and 1.0 < summary['sim_time_s'] < 12.0, summary
    assert np.load(out / 'states.npz')['position'].shape[0] == \
        round(summary['sim_time_s'] * 40) + 1
    from mcap.reader import make_reader

    with open(out / 'recording' / 'recording_0.mcap', 'rb') as stream:   # complete: it has
        assert make_reader(stream).get_summary().statistics.message_count > 100   # its summary
    assert (out / 'recording' / 'metadata.yaml').exists()   # a rosbag2 bag
    assert not list(out.glob('.*.part'))


#: swarm_up whose own rclpy shutdown never returns (rclpy has shutdown deadlocks of this kind;
#: its node processes are ordinary), with the teardown deadline of argv[1] seconds.
STUCK_SWARM_UP = '''
import sys, threading, rclpy
rclpy.try_shutdown = lambda *args, **kwargs: threading.Event().wait()
from swarm_sim.ros import lifecycle
lifecycle.TEARDOWN_DEADLINE_S = float(sys.argv[1])
from swarm_sim.tools.swarm_up import main
sys.exit(main(sys.argv[2:]))
'''
STUCK_FLIGHT = ['--quiet', '--drones', '1', '--duration', '1', '--controller', 'boids']


def _assert_complete_run_folder(out, steps):
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['completed'] and summary['failure'] is None, summary
    assert np.load(out / 'states.npz')['position'].shape == (steps, 1, 3)
    assert (out / 'trajectory.png').stat().st_size > 0


@pytest.mark.serial   # it bounds the exit in seconds
def test_blocked_teardown_exits_within_its_deadline_with_the_run_folder_written(tmp_path):
    out = tmp_path / 'run'
    result = subprocess.run([sys.executable, '-c', STUCK_SWARM_UP, '3', '--output', str(out),
                             *STUCK_FLIGHT], capture_output=True, text=True, timeout=300)
    exited = time.time()
    assert result.returncode == 0, result.stderr[-3000:]
    warnings = [line for line in result.stderr.splitlines() if line.startswith('warning:')]
    assert warnings == [
        'warning: rclpy shutdown did not finish within 3 s; going on without it'], \
        result.stderr[-3000:]
    _assert_complete_run_folder(out, 41)   # written before the teardown began
    # From the results to the exit: the graph's stop (about a second), then the 3 s deadline.
    assert exited - (out / 'summary.json').stat().st_mtime < 3.0 + 10.0
    assert not pgrep('--ros-args -r __ns:='), 'node processes left behind'


@pytest.mark.serial   # it bounds the exit in seconds
def test_sigterm_during_a_blocked_teardown_ends_swarm_up_and_its_nodes_in_seconds(tmp_path):
    out = tmp_path / 'run'
    process = subprocess.Popen([sys.executable, '-c', STUCK_SWARM_UP, '120', '--output',
                                str(out), *STUCK_FLIGHT], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not (out / 'summary.json').exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (out / 'summary.json').exists(), 'no run folder'
        process.send_signal(signal.SIGTERM)   # the teardown began: the graph is stopping
        signalled = time.monotonic()
        _, stderr = process.communicate(timeout=60)
        took = time.monotonic() - signalled
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert took < 8.0, (took, stderr[-3000:])   # not the 120 s deadline
    assert 'cut short by a signal; going on without it' in stderr, stderr[-3000:]
    _assert_complete_run_folder(out, 41)
    assert not pgrep('--ros-args -r __ns:='), 'node processes left behind'


@pytest.mark.parametrize('args, shielded', [
    (['--controller', 'gnn'], True), (['--controller', 'gnn', '--no-shield'], False),
    (['--controller', 'boids'], False), (['--controller', 'boids', '--shield'], True)])
def test_the_gnn_flies_shielded_by_default(tmp_path, args, shielded):
    result, summary, _ = swarm_up(tmp_path, '--transport', 'inproc', '--duration', '1', *args)
    assert result.returncode == 0, result.stderr
    assert summary['shield'] is shielded


def test_noise_alone_flies_the_noise_configuration_without_contact(tmp_path):
    """``swarm_up --noise 0.8`` alone flies docs/noise.md's configuration for noisy perception
    (gnn_robust_arrive, the controllers' Kalman filter at the noise's sigma, the shield as the
    GNN flies by default) on one fixed noisy episode of the deployment scenario at sigma 0.8,
    through the composed graph in lockstep.

    Seed 601 is one of the tune seeds (600-679) the configuration was chosen on; it flies this
    episode without contact (in-process: closest pair 0.30 m, 3 of 5 drones inside the 0.75 m
    tolerance at the end, 12 s). docs/noise.md has the held-out figures.
    """
    result, summary, states = swarm_up(tmp_path, '--noise', '0.8', '--seed', '601', '--compose')
    assert result.returncode == 0, result.stderr[-3000:]
    assert summary['completed'] and summary['late_inputs'] == 0
    assert summary['model'] == 'gnn_robust_arrive'   # the model trained for noise
    assert summary['shield'] is True and summary['filter_sigma'] == 0.8
    assert summary['filter_motion'] == 'cv'   # the default model of the neighbours' motion
    assert summary['noise']['position_sigma'] == 0.8
    assert summary['collisions'] == 0, summary['per_drone']
    start, final = states['position'][0, :, :2], states['position'][-1, :, :2]
    # Every drone flew at least halfway to the goal (they start 4.2-5.3 m away).
    assert np.all(np.linalg.norm(final - GOAL, axis=1)
                  < 0.5 * np.linalg.norm(start - GOAL, axis=1)), final
