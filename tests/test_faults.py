"""Faults during flight, through the real graph (one process per node, as on drones).

Each test starts ``ros2 run swarm_sim swarm_up`` as a user would and breaks something while
the swarm flies: a controller killed and restarted, the simulator killed, relays losing half
the observations, a PID killed (real time) or hung (lockstep), and a flood of garbage on the
command topics.
"""

import fault_flights as ff  # tests/fault_flights.py
import numpy as np
import pytest
from sim_clock import SimClock  # tests/sim_clock.py


PID_HZ = ff.PID_HZ


#: Real-time fault flights (and lockstep ones whose step timeout is wall-clock): alone.
pytestmark = pytest.mark.serial


@pytest.fixture
def sim_clock():
    """The simulator's /clock, followed from before the test starts its swarm."""
    with SimClock() as clock:
        yield clock


def test_killed_controller_hovers_then_rejoins_when_restarted(tmp_path, sim_clock):
    # Real time: what the flight looks like after the kill (contacts, who ends at the goal)
    # depends on late ticks while the restarted process imports torch; benchmarks/
    # bench_faults.py keeps those statistics. Here: the fault is handled.
    # Killed on the way (the default GNN's drones reach the goal at 3.5-5.1 s: a kill at 5 s,
    # as before 2026-12-18, found drone 4 there already, with nowhere left to fly).
    flight = ff.killed_controller_restarted(tmp_path / 'run', sim_clock, kill_at_s=3.0)
    summary = flight.summary
    # Drone 4 flew on its PID's failsafe until the new controller took over: reported, exit 1.
    assert flight.code == 1, flight.stderr
    assert "flew on its PID's failsafe, without its controller (4: " in flight.stderr
    assert summary['failsafe_s_per_drone'][:4] == [0.0] * 4
    assert summary['first_uncontrolled_s_per_drone'][4] >= 3.0
    assert [d['node'] for d in summary['node_deaths']] == ['/drone4/controller'], flight.stderr
    assert [r['node'] for r in summary['node_restarts']] == ['/drone4/controller']
    assert 'restarted /drone4/controller' in flight.stderr
    assert summary['sim_time_s'] == 20.0 and summary['missing_states'] == 0
    # The death is dated by the simulator's clock, not before the kill.
    died_s = summary['node_deaths'][0]['sim_time_s']
    assert 3.0 <= died_s <= flight.extra['killed_at_sim_s'] + 2.0, summary['node_deaths']
    # While it was down (from the 0.5 s setpoint timeout on, and once the failsafe has stopped
    # it from its cruise: 1 to 2 s after the death) drone 4 held its position: the PID's
    # failsafe, a fixed law of sim time. Measured at 3 s (2 runs, 2026-12-18): it moved 0.06 m
    # in that second, 0.10-0.13 m from 0.75 s on (still braking), 0.02-0.03 m from 1.5 s on;
    # the restarted controller took over later than 3 s after the death.
    died = round(died_s * PID_HZ)
    held = flight.positions[died + 40:died + 80, 4]
    assert np.ptp(held[:, 0]) < 0.15 and np.ptp(held[:, 1]) < 0.15
    # ... then its new controller flew it on: it ends much nearer the goal than it hovered.
    hovering = flight.goal_distance([4], step=died + 80)[0]
    assert flight.goal_distance([4])[0] < 0.5 * hovering, (hovering, flight.positions[-1, 4])


def test_killed_simulator_is_noticed_by_every_node_and_the_run_folder_kept(tmp_path, sim_clock):
    flight = ff.killed_simulator(tmp_path / 'run', sim_clock, kill_at_s=3.0)
    summary = flight.summary
    assert flight.code == 1 and 'the simulator (/sim) died' in flight.stderr
    assert not summary['completed'] and 2.0 < summary['sim_time_s'] < 5.0
    assert flight.positions.shape[0] == round(summary['sim_time_s'] * PID_HZ) + 1
    others = {p.stem for p in (flight.out / 'logs').glob('*.log')} - {'sim'}
    notice = flight.extra['notice_s']
    # Every node (metrics, and every relay, controller and PID) said the simulator is gone,
    # after it went (each watches for silence on its own input: 0.75-1 s of wall time; the
    # bring-up lets them notice before it stops them, see swarm_up_ros.SIM_DEATH_GRACE_S).
    assert set(notice) == others, sorted(others - set(notice))
    assert all(seconds > 0 for seconds in notice.values()), notice


def test_relays_losing_half_the_observations_still_reach_the_goal(tmp_path):
    out = tmp_path / 'run'
    process = ff.start_swarm(out, '--controller', 'boids', '--dropout', '0.5', '--compose')
    flight = ff.finish(process, out)
    assert flight.code == 0, flight.stderr
    assert flight.summary['noise']['dropout'] == 0.5
    assert flight.summary['drones_at_goal'] == 5 and flight.summary['collisions'] == 0


def test_dead_pid_in_real_time_is_late_and_the_others_fly_on(tmp_path, sim_clock):
    flight = ff.dead_pid_realtime(tmp_path / 'run', sim_clock, kill_at_s=2.0)
    summary = flight.summary
    # Drone 2 fell with stopped rotors: reported, exit 1.
    assert flight.code == 1 and 'flew with stopped rotors, without its PID (' in flight.stderr
    assert summary['rotors_stopped_s_per_drone'][2] > 5.0
    assert [d['node'] for d in summary['node_deaths']] == ['/drone2/pid'], flight.stderr
    died_s = summary['node_deaths'][0]['sim_time_s']
    assert 2.0 <= died_s <= flight.extra['killed_at_sim_s'] + 2.0, summary['node_deaths']
    # Every step after the death (but the simulator's first wait) is a late input of drone 2.
    died = round(died_s * PID_HZ)
    late = summary['late_inputs_per_drone']
    assert late[2] >= flight.positions.shape[0] - died - 2 * PID_HZ, late
    assert flight.positions[-1, 2, 2] < 0.1                  # its rotors stopped: it fell
    # The others flew on: each ended far nearer the goal than it started (4.0-4.6 m away).
    # Where exactly, and whether they touched, is real-time flight quality (bench_faults.py):
    # a drone whose own commands came late (the simulator stops rotors after 0.5 s without
    # one) or that touched something may fall for reasons of its own. CI on 2026-12-18 had
    # drone 3 down at 0.8 s, 1.2 s before the kill, on a slow day; 11 flights here (8 beside a
    # busy process, `bench_faults.py pid --repeats 8 --hog 1`) had none. So: every other drone
    # that kept its commands and touched nothing flew on, and those are most of them.
    per_drone = summary['per_drone']
    steps = flight.positions.shape[0] - 1
    others = [0, 1, 3, 4]
    clean = [i for i in others if per_drone[i]['collisions'] == 0 and late[i] < 0.1 * steps]
    assert len(clean) >= 3, (per_drone, late)
    assert np.all(flight.goal_distance(clean) < 0.5 * flight.goal_distance(clean, step=0)), \
        (clean, flight.positions[-1])


def test_hung_pid_in_lockstep_costs_one_timeout_and_the_others_fly_on(tmp_path, sim_clock):
    # Boids: cohesion would pull the others towards the fallen drone if it stayed in their
    # view; without FLAG_ALIVE it is out of the swarm.
    flight = ff.hung_pid_lockstep(tmp_path / 'run', sim_clock, hang_at_s=1.0)
    summary = flight.summary
    # Drone 2 fell with stopped rotors: reported, exit 1, and only drone 2.
    assert flight.code == 1 and 'flew with stopped rotors, without its PID (2: ' in flight.stderr
    stopped = summary['rotors_stopped_s_per_drone']
    assert stopped[2] > 5.0 and stopped[:2] + stopped[3:] == [0.0] * 4, stopped
    # One timeout on drone 2, then the simulator stops waiting for it (not one per step) ...
    timeouts = flight.logs(r'sent no motor command .* not waiting for them')
    assert len(timeouts['sim']) == 1 and timeouts['sim'][0][1].count('[2]') == 1, timeouts
    # ... so every later step is a late input of drone 2 alone, and none of the others'.
    late = summary['late_inputs_per_drone']
    assert late[2] > 100 and late[0] == late[1] == late[3] == late[4] == 0, late
    # Where the stop lands in sim time follows the load (lockstep flies as fast as it can), and
    # with it where drone 2 falls; the others reach the goal from any of those (1.0-2.5 s).
    print(f"hung at sim time {flight.extra['hung_at_sim_s']:.2f} s; others' goal distances "
          f'{flight.goal_distance([0, 1, 3, 4]).round(2).tolist()}')
    assert np.all(flight.goal_distance([0, 1, 3, 4]) <= 0.75), flight.positions[-1]


def test_flood_of_garbage_commands_is_rejected_and_nothing_crashes(tmp_path, sim_clock):
    """10,000 messages/s for 4 s on one drone's cmd_vel, then on another's motor_rpm.

    On this 2-core machine the flooding process takes a core itself; the nodes reject what
    they can take and DDS drops the rest. A flood of motor_rpm also drops that drone's good
    commands in the simulator's reader (its history is shared by every writer), so that
    drone's commands come late: it is the others that must fly on.
    """
    flight = ff.flood(tmp_path / 'run', sim_clock)
    summary = flight.summary
    assert not summary['node_deaths'], flight.stderr   # nothing crashed
    # A drone whose good commands the flood crowded out past its timeouts flew on a failsafe:
    # then, and only then, the run says so and exits 1.
    assert flight.code == (0 if summary['failure'] is None else 1), flight.stderr
    assert summary['failure'] is None or ' flew ' in summary['failure'], summary['failure']
    floods = flight.extra['floods']
    assert all(f['code'] == 0 for f in floods), floods
    rejected = flight.extra['rejected']
    # Garbage was rejected where it arrived (counted, never applied), at most as much as sent.
    assert 0 < rejected.get('drone0_pid', 0) <= floods[0]['sent'], rejected
    assert 0 < rejected.get('sim', 0) <= floods[1]['sent'], rejected
    # The flooded PID kept answering the simulator. How many of its steps come late follows the
    # machine's load (real time; the flood and the flooding process on 2 cores), as it does for
    # the drones nobody flooded: of 960 steps, 36-104 late beside one busy process (3 flights,
    # `python benchmarks/bench_faults.py flood --repeats 3 --hog 1`; the others 9-97), 226
    # beside three flights of other runs. The bound, 60 %, is 5x the worst beside one.
    late = summary['late_inputs_per_drone']
    steps = flight.positions.shape[0] - 1
    assert late[0] <= 0.6 * steps, late
    print(f'late inputs per drone {late}; rejected {rejected}; real-time factor '
          f"{summary['real_time_factor']:.3f}")


@pytest.fixture(autouse=True)
def no_orphans():
    """Every node process of a test is gone when it ends (swarm_up stops what it started)."""
    yield
    mine = ff.pgrep('--ros-args -r __ns:=')
    assert not mine, f'node processes left behind: {mine}'
