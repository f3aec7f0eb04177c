"""Several hosts on one machine: the simulator on one, the drones' nodes on three others.

Each host is a network namespace; a bridge in the simulator's joins them (tests/netns.py), so
all traffic stays inside them and crosses a real (virtual) network: DDS discovery by multicast
over the subnet (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``), UDP only
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: shared memory would bypass the links). The swarm flies
the demo scenario through ``swarm_up --prefix``.

In lockstep every step waits for every drone's command, across the links too: the flight across
four hosts is the same flight, bit for bit, as the one composed in one process, and that holds
when one drone's link gets 50 ms of delay and 10 % loss each way (the link only slows it). As on
a real Crazyflie, whose PID runs on board, that drone's PID sits with its body (the simulator's
host) and only its relay and controller talk over the bad link, with Fast DDS timing for lossy
links (config/fastdds/lossy_links.xml: a lost reliable sample is repaired in about 50 ms, not
3 s). One flight in real time checks what holds whatever its ticks' timing.
Needs root and iproute2; skipped with the reason elsewhere.
"""

import json
import os
import shutil
import subprocess

from netns import fly_across, Hosts, unavailable  # tests/netns.py
import numpy as np
import pytest


GOAL = np.array([3.0, 3.0])
PID_HZ = 40   # rows of states.npz per second
DURATION_S = 16.0
REASON = unavailable()
pytestmark = [pytest.mark.skipif(REASON is not None, reason=f'several hosts: {REASON}'),
              pytest.mark.xdist_group('netns')]   # the module's hosts, made once
SPREAD = [('/drone[01]/*', 1), ('/drone[23]/*', 2), ('/drone4/*', 3)]


@pytest.fixture(scope='module')
def hosts():
    with Hosts(4) as network:
        yield network


@pytest.fixture(scope='module')
def one_process(tmp_path_factory):
    """The same flight composed in one process, in lockstep, on this machine's loopback."""
    out = tmp_path_factory.mktemp('composed')
    result = subprocess.run([shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet',
                             '--output', str(out), '--compose', '--controller', 'gnn',
                             '--duration', str(DURATION_S)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    return summary, np.load(out / 'states.npz')['position']


def assert_reached_the_goal_as_in_one_process(summary, positions, one_process):
    reference_summary, reference = one_process
    assert summary['completed'] and summary['missing_states'] == 0 and not summary['node_deaths']
    assert summary['late_inputs'] == 0, summary['late_inputs_per_drone']
    assert summary['drones_at_goal'] == 5 and summary['collisions'] == 0, summary['per_drone']
    np.testing.assert_array_equal(positions, reference)   # bit for bit
    assert summary['episode_reward'] == reference_summary['episode_reward']


def test_drones_on_three_other_hosts_reach_the_goal_bit_for_bit_as_in_one_process(
        hosts, one_process, tmp_path):
    summary, positions = fly_across(hosts, tmp_path / 'run', SPREAD, duration=DURATION_S)
    assert_reached_the_goal_as_in_one_process(summary, positions, one_process)
    logs = {p.stem for p in (tmp_path / 'run' / 'logs').glob('*.log')}
    assert len(logs) == 17   # each node ran (and logged) where its prefix put it


def test_drone_behind_a_slow_lossy_link_reaches_the_goal_bit_for_bit_as_in_one_process(
        hosts, one_process, tmp_path):
    how = hosts.impair(3, delay_s=0.05, loss=0.1)
    # Drone 4's PID flies on board (with the simulated body); its relay and controller on
    # host 3, behind the link.
    placement = [('/drone4/pid', 0), ('/drone4/*', 3), *SPREAD[:2]]
    summary, positions = fly_across(hosts, tmp_path / 'run', placement, lossy_profile=True,
                                    duration=DURATION_S)
    relay = hosts.relays[0] if hosts.relays else None
    if relay is not None:   # the userspace netem: the link did drop and delay frames
        assert how == 'userspace netem'
        assert relay.stats['dropped'] > 0.05 * relay.stats['seen'] > 50
    assert_reached_the_goal_as_in_one_process(summary, positions, one_process)


@pytest.mark.serial   # real time: how its ticks arrive depends on the load
def test_real_time_flight_across_hosts_completes_and_every_drone_flies_most_of_the_way(
        tmp_path):
    """Real time, on hosts of its own (clean links): what holds whatever the ticks' timing.

    How well it flies (contacts, drones at the goal: drone 4 passes the obstacle with 6-31 cm
    to spare in real time, and 1 of 18 flights had a contact) depends on when ticks arrive:
    ``benchmarks/bench_netns.py`` records it over repeated flights.
    """
    with Hosts(4, prefix=f'sw{os.getpid() % 100000}rt') as clean:   # beside the module's
        summary, positions = fly_across(clean, tmp_path / 'run', SPREAD, duration=DURATION_S,
                                        clock='realtime')
    assert summary['completed'] and summary['missing_states'] == 0 and not summary['node_deaths']
    assert positions.shape[0] == round(DURATION_S * PID_HZ) + 1
    start = np.linalg.norm(positions[0, :, :2] - GOAL, axis=1)       # 4.0-4.6 m
    final = np.linalg.norm(positions[-1, :, :2] - GOAL, axis=1)
    assert np.all(final < 0.5 * start), positions[-1]   # every drone flew most of the way
    assert np.all(positions[-1, :, 2] > 0.3), positions[-1]   # and none fell
    logs = {p.stem for p in (tmp_path / 'run' / 'logs').glob('*.log')}
    assert len(logs) == 17   # each node ran (and logged) where its prefix put it
