"""Several hosts on one machine: the simulator on one, the drones' nodes on three others.

Each host is a network namespace; a bridge in the simulator's joins them (tests/netns.py), so
all traffic stays inside them and crosses a real (virtual) network: DDS discovery by multicast
over the subnet (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``), UDP only
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: shared memory would bypass the links). The swarm flies
the demo scenario in real time through ``swarm_up --prefix``.

Then one drone's link gets 50 ms of delay and 10 % loss each way. A PID closing its 40 Hz motor
loop over that link gets every state 50 ms late and answers 100 ms late, four PID periods: its
drone fails (measured in benchmarks/bench_netns.py and the README). As on a real Crazyflie, whose
PID runs on board, the drone's PID then sits with its body (the simulator's host) and only its
relay and controller talk over the bad link, with Fast DDS timing for lossy links
(config/fastdds/lossy_links.xml: a lost reliable sample is repaired in about 50 ms, not 3 s).
Needs root and iproute2; skipped with the reason elsewhere.
"""


from netns import fly_across, Hosts, unavailable  # tests/netns.py
import numpy as np
import pytest


GOAL = np.array([3.0, 3.0])
REAL_TIME_CONTACTS = 1
PID_HZ = 40   # rows of states.npz per second
# Real time flies the demo less exactly than lockstep (whose centroid settles 0.05 m from the
# goal): at the scenario's 12 s the centroid was 0.03-0.31 m from the goal over 18 flights
# across these hosts, and once settled it moves by a few centimetres from one instant to the
# next. So the flights last 16 s and the centroid is taken over their last 2 s (0.02-0.20 m in
# 10 flights); the bounds stay the demo's.
DURATION_S = 16.0
REASON = unavailable()
pytestmark = pytest.mark.skipif(REASON is not None, reason=f'several hosts: {REASON}')


def assert_reached_goal_safely(summary, positions, centroid_m=0.3):
    final = positions[-1, :, :2]
    settled = positions[-2 * PID_HZ:, :, :2].mean(axis=1)   # the centroid over the last 2 s
    assert np.linalg.norm(settled - GOAL, axis=1).mean() <= centroid_m, final
    assert np.all(np.linalg.norm(final - GOAL, axis=1) <= 0.75), final
    assert summary['drones_at_goal'] == 5
    # Real time through a process per node is not repeatable: drone 4 passes the obstacle with
    # 6-31 cm to spare (22 cm in lockstep), and 1 of the 18 flights above had a contact
    # (benchmarks/bench_netns.py, README). One contact is the measured spread.
    assert summary['collisions'] <= REAL_TIME_CONTACTS, summary['per_drone']


SPREAD = [('/drone[01]/*', 1), ('/drone[23]/*', 2), ('/drone4/*', 3)]


@pytest.fixture(scope='module')
def hosts():
    with Hosts(4) as network:
        yield network


def test_drones_on_three_other_hosts_fly_to_the_goal(hosts, tmp_path):
    summary, positions = fly_across(hosts, tmp_path / 'run', SPREAD, duration=DURATION_S)
    assert_reached_goal_safely(summary, positions)
    logs = {p.stem for p in (tmp_path / 'run' / 'logs').glob('*.log')}
    assert len(logs) == 17   # each node ran (and logged) where its prefix put it


def test_one_drone_behind_a_slow_lossy_link_still_reaches_the_goal(hosts, tmp_path):
    how = hosts.impair(3, delay_s=0.05, loss=0.1)
    # Drone 4's PID flies on board (with the simulated body); its relay and controller on
    # host 3, behind the link.
    placement = [('/drone4/pid', 0), ('/drone4/*', 3), *SPREAD[:2]]
    summary, positions = fly_across(hosts, tmp_path / 'run', placement,
                                    lossy_profile=True, duration=DURATION_S)
    relay = hosts.relays[0] if hosts.relays else None
    if relay is not None:   # the userspace netem: the link did drop and delay frames
        assert how == 'userspace netem'
        assert relay.stats['dropped'] > 0.05 * relay.stats['seen'] > 50
    # The drone acting 100 ms late passes the obstacle on the far side now and then, and the
    # swarm settles around the goal in another shape: centroid 0.32 m off (drone 4 still 0.73
    # m from the goal, inside the tolerance) in 1 of 9 flights, 0.05-0.16 m in the others.
    assert_reached_goal_safely(summary, positions, centroid_m=0.4)
