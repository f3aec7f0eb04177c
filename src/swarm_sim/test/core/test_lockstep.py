"""The sim's and the PID's wait decisions on a clock the test hands in: no rclpy, no sleep."""

import numpy as np
import pytest

from swarm_sim.core.lockstep import (
    CommandWait,
    ReadyRoster,
    SilenceWatch,
    StepBarrier,
    TickMonitor,
)


def barrier(n=3, now=100.0):
    b = StepBarrier(n, step_timeout_s=2.0, first_step_timeout_s=15.0, resend_s=0.2,
                    startup_timeout_s=30.0, now=now)
    b.reset(now)
    return b


# -- StepBarrier ----------------------------------------------------------------------------

def test_a_step_advances_once_every_drone_sent_its_command():
    b = barrier()
    b.published(100.0)
    for drone in (0, 1):
        b.arrived(drone)
        assert b.decide(100.1, step=5) == b.WAIT
    b.arrived(2)
    assert b.decide(100.1, step=5) == b.ADVANCE
    b.advanced(100.1)
    assert not b.received.any()
    assert b.decide(100.15, step=6) == b.WAIT


def test_the_state_is_resent_while_nothing_comes():
    b = barrier()
    assert b.decide(100.0, step=3) == b.RESEND       # never published
    b.published(100.0)
    assert b.decide(100.1, step=3) == b.WAIT
    assert b.decide(100.25, step=3) == b.RESEND


def test_a_silent_drone_is_given_up_on_after_the_timeout_and_not_waited_for_again():
    b = barrier()
    b.published(100.0)
    b.arrived(0)
    b.arrived(2)
    assert b.decide(101.9, step=5) != b.GIVE_UP
    assert b.decide(102.1, step=5) == b.GIVE_UP
    assert b.give_up().tolist() == [1]
    b.advanced(102.1)
    # Next step: drone 1 is not waited for, so the others' commands are enough.
    b.arrived(0)
    b.arrived(2)
    assert b.decide(102.2, step=6) == b.ADVANCE
    b.advanced(102.2)
    # It answers again (a command for this step or the one before): waited for from now on.
    assert not b.answers_again(1, command_step=4, step=7)
    assert b.answers_again(1, command_step=6, step=7)
    b.arrived(0)
    b.arrived(2)
    assert b.decide(102.3, step=7) != b.ADVANCE


def test_step_zero_waits_for_discovery_longer():
    b = barrier()
    b.published(100.0)
    assert b.timeout_s(0) == 15.0 and b.timeout_s(1) == 2.0
    b.published(110.0)
    assert b.decide(110.0, step=0) == b.WAIT
    assert b.decide(115.1, step=0) == b.GIVE_UP


def test_a_drone_whose_pid_is_gone_is_not_waited_for():
    b = barrier()
    b.published(100.0)
    b.arrived(0)
    b.arrived(2)
    # The graph is asked only once the step has waited live_check_s, about whom it waits for.
    assert not b.live_check_due(100.1) and b.live_check_due(100.25)
    assert b.waiting_for().tolist() == [1]
    b.set_live([False], 100.25, drones=b.waiting_for())
    assert not b.live_check_due(100.3) and b.live_check_due(100.5)
    assert b.decide(100.25, step=1) == b.ADVANCE
    assert b.give_up().size == 0     # a dead drone is not marked unresponsive


def test_a_step_whose_commands_come_in_time_asks_the_graph_nothing():
    b = barrier()
    b.published(100.0)
    for drone in range(3):
        b.arrived(drone)
    b.advanced(100.05)
    assert not b.live_check_due(100.2) and b.waiting_for().size == 3


def test_a_drone_marked_gone_is_waited_for_again_once_its_command_comes():
    b = barrier()
    b.set_live([False, True, True], 100.0)
    b.arrived(1)
    b.arrived(2)
    assert b.decide(100.01, step=1) == b.ADVANCE
    b.advanced(100.01)
    b.arrived(0)   # its PID is back: its command came
    b.advanced(100.02)
    b.arrived(1)
    b.arrived(2)
    assert not b.all_in() and b.waiting_for().tolist() == [0]


def test_a_reset_waits_for_every_drone_again():
    b = barrier()
    b.published(100.0)
    b.decide(103.0, step=5)
    b.give_up()
    assert b.unresponsive.all()
    b.reset(200.0)
    assert not b.unresponsive.any() and b.waited(200.5) == 0.5
    assert b.resend_due(200.0)


def test_the_episode_starts_when_ready_or_after_the_startup_timeout():
    b = StepBarrier(2, 2.0, 15.0, 0.2, startup_timeout_s=30.0, now=50.0)
    assert not b.start_due(60.0, ready=False)
    assert b.start_due(60.0, ready=True)
    assert b.start_due(80.1, ready=False)


# -- TickMonitor ----------------------------------------------------------------------------

def test_realtime_ticks_later_than_one_and_a_half_periods_miss_a_period():
    m = TickMonitor(0.025)
    assert m.tick(10.0) == (None, False)
    interval, missed = m.tick(10.025)
    assert np.isclose(interval, 0.025) and not missed
    interval, missed = m.tick(10.065)
    assert np.isclose(interval, 0.04) and missed


# -- CommandWait ----------------------------------------------------------------------------

def test_a_tick_waits_for_a_controller_not_discovered_yet_the_start_up_wait():
    w = CommandWait(cmd_wait_timeout_s=3.0, first_tick_wait_s=10.0)
    assert w.check_due(0.0)
    w.publishers(0, 0.0)
    assert w.expects() and not w.seen
    w.begin(0.0)
    assert w.decide(9.9, tick_ns=200_000_000) == w.WAIT
    assert w.decide(10.1, tick_ns=200_000_000) == w.TIMED_OUT
    assert w.unresponsive and not w.expects()


def test_a_live_controller_gets_the_short_wait_except_on_tick_zero():
    w = CommandWait(3.0, 10.0)
    w.publishers(1, 5.0)
    assert w.seen and w.live and w.expects()
    w.begin(5.0)
    assert w.limit_s(0) == 10.0 and w.limit_s(200_000_000) == 3.0
    assert w.decide(8.1, tick_ns=200_000_000) == w.TIMED_OUT
    w.answered()
    assert w.expects()


def test_a_controller_without_publisher_for_a_second_is_gone_and_not_waited_for():
    w = CommandWait(3.0, 10.0, gone_after_s=1.0, check_every_s=0.2)
    w.publishers(1, 0.0)
    w.begin(0.5)
    assert not w.check_due(0.1) and w.check_due(0.3)
    w.publishers(0, 0.6)   # a query can miss a live publisher for a moment
    assert w.live and w.decide(0.6, tick_ns=200_000_000) == w.WAIT
    w.publishers(0, 1.1)
    assert not w.live and not w.expects()
    assert w.decide(1.1, tick_ns=200_000_000) == w.GONE
    assert not w.unresponsive     # gone is not the same as timed out
    w.publishers(1, 2.0)
    assert w.expects()


def test_a_controller_that_keeps_sending_is_not_looked_up_between_waits():
    w = CommandWait(3.0, 10.0, gone_after_s=1.0, check_every_s=0.2)
    assert w.check_due(0.0, waiting=False)     # not seen yet: looked up
    w.publishers(1, 0.0)
    assert not w.check_due(0.5, waiting=False) and w.check_due(0.5, waiting=True)
    w.answered(2.0)                            # a setpoint is a sighting of its publisher
    w.publishers(0, 2.5)                       # a query that misses it half a second later
    assert w.live and w.expects()
    w.publishers(0, 3.1)
    assert not w.live and w.check_due(3.4, waiting=False)   # gone: looked up until it is back
    w.answered(4.0)
    assert w.live and w.expects() and not w.check_due(4.5, waiting=False)


# -- SilenceWatch ---------------------------------------------------------------------------

def test_an_input_is_silent_after_the_limit_once_and_back_when_it_comes():
    w = SilenceWatch(0.75)
    assert w.check(100.0) is None             # nothing came yet: waiting, not silent
    assert not w.fed(100.0)
    assert w.check(100.7) is None and not w.silent
    silence = w.check(100.8)
    assert silence is not None and abs(silence - 0.8) < 1e-9
    assert w.silent and abs(w.silent_for(101.5) - 1.5) < 1e-9
    assert w.check(102.0) is None             # said once per silence
    assert w.fed(102.1) and not w.silent      # back
    assert w.silent_for(102.2) == 0.0


# -- ReadyRoster ----------------------------------------------------------------------------

def test_the_roster_is_complete_once_every_drones_relay_controller_and_pid_announced():
    roster = ReadyRoster(2)
    order = [('pid', 1), ('relay', 0), ('controller', 0), ('pid', 0), ('relay', 1)]
    for t, (role, drone) in enumerate(order):
        assert roster.announce(role, drone, float(t), setup_s=1.5)
        assert not roster.all_ready()
    assert roster.missing() == [('controller', 1)]
    assert roster.describe_missing() == '/drone1/controller'
    assert roster.announce('controller', 1, 9.0)
    assert roster.all_ready() and roster.missing() == []
    assert [key for key, _ in roster.last(2)] == [('relay', 1), ('controller', 1)]


def test_the_roster_keeps_the_first_announcement_and_sets_aside_unexpected_ones():
    roster = ReadyRoster(2, roles=('pid',))
    assert roster.announce('pid', 0, 1.0) and roster.announce('pid', 0, 5.0)   # a restart
    assert roster.ready_at[('pid', 0)] == 1.0
    assert not roster.announce('controller', 0, 2.0)   # not waited for
    assert not roster.announce('pid', 7, 2.0)          # no such drone
    assert roster.unexpected == [('controller', 0), ('pid', 7)]
    assert roster.missing() == [('pid', 1)]
    assert roster.label('relay', 3) == '/drone3/noise_relay'


def test_the_roster_names_at_most_a_few_missing_nodes():
    roster = ReadyRoster(3)
    assert roster.describe_missing(limit=2) == \
        '/drone0/noise_relay, /drone0/controller and 7 more'
    with pytest.raises(ValueError, match='unknown roles'):
        ReadyRoster(1, roles=('pilot',))
