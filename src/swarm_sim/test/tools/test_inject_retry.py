"""``inject`` sends its parameter request again when a reply is lost (no ROS graph needed).

Seen in a README run on a loaded machine: one relay's reply never came and ``inject --all``
waited its whole timeout while the flight ended. The parameter client here is a stand-in that
loses the first reply, so the test is about ``inject``'s waiting, not about DDS.
"""

import time

import rclpy
from rclpy.parameter import Parameter

from swarm_sim.tools import inject


class _Result:
    def __init__(self):
        self.results = [type('R', (), {'successful': True, 'reason': ''})()]


class _Future:
    def __init__(self, answered):
        self.answered = answered

    def done(self):
        return self.answered

    def result(self):
        return _Result()


class _LosesTheFirstReply:
    sent = 0

    def __init__(self, node, target):
        pass

    def wait_for_services(self, timeout_sec):
        return True

    def set_parameters(self, parameters):
        type(self).sent += 1
        return _Future(answered=type(self).sent > 1)


def test_a_lost_reply_is_asked_again(monkeypatch, capsys):
    monkeypatch.setattr('rclpy.parameter_client.AsyncParameterClient', _LosesTheFirstReply)
    rclpy.init()   # the default context, as inject's main uses (its spin_once does)
    node = rclpy.create_node('inject_retry_probe')
    try:
        start = time.monotonic()
        took = inject._set(node, '/drone2/noise_relay', [Parameter('position_sigma', value=0.3)],
                           {'position_sigma': 0.3}, timeout=30.0)
        waited = time.monotonic() - start
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    assert took
    assert _LosesTheFirstReply.sent == 2
    assert waited < 30.0   # answered by the second request, not by the timeout
    assert '/drone2/noise_relay: position_sigma=0.3' in capsys.readouterr().out
