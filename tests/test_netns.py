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
PID_HZ = 40   # rows of states.npz per second
DURATION_S = 16.0
REASON = unavailable()
pytestmark = pytest.mark.skipif(REASON is not None, reason=f'several hosts: {REASON}')


def assert_flew_across(summary, positions):
    """What must hold for any real-time flight across the hosts, whatever its ticks' timing.

    How well it flies (contacts, drones at the goal, the settled centroid: drone 4 passes the
    obstacle with 6-31 cm to spare in real time, and 1 of 18 flights had a contact) depends on
    when ticks arrive: ``benchmarks/bench_netns.py`` records those over repeated flights.
    """
    assert summary['completed'] and summary['missing_states'] == 0 and not summary['node_deaths']
    assert positions.shape[0] == round(DURATION_S * PID_HZ) + 1
    start = np.linalg.norm(positions[0, :, :2] - GOAL, axis=1)       # 4.0-4.6 m
    final = np.linalg.norm(positions[-1, :, :2] - GOAL, axis=1)
    assert np.all(final < 0.5 * start), positions[-1]   # every drone flew most of the way
    assert np.all(positions[-1, :, 2] > 0.3), positions[-1]   # and none fell


SPREAD = [('/drone[01]/*', 1), ('/drone[23]/*', 2), ('/drone4/*', 3)]


@pytest.fixture(scope='module')
def hosts():
    with Hosts(4) as network:
        yield network


def test_drones_on_three_other_hosts_fly_to_the_goal(hosts, tmp_path):
    summary, positions = fly_across(hosts, tmp_path / 'run', SPREAD, duration=DURATION_S)
    assert_flew_across(summary, positions)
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
    # swarm settles around the goal in another shape (bench_netns.py: centroid 0.05-0.32 m off
    # in 9 flights); that it flies the way at all is what must hold.
    assert_flew_across(summary, positions)
