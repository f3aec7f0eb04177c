"""QoS over rclpy: a real-time reader that records the flight loses no state when it stalls."""

import numpy as np
import rclpy
from swarm_testing import spin_until

from swarm_msgs.msg import SwarmState
from swarm_sim.ros import qos
from swarm_sim.ros.codec import fill_swarm_state


def test_a_stalled_recording_reader_keeps_every_realtime_state(ros_context, executor):
    # The simulator publishes real-time states best effort. A reader whose executor is busy
    # for a second (the bring-up while a restarted controller imports torch) finds, at depth
    # 5, only the newest 5 of the 40 states sent meanwhile; the recording QoS keeps them all.
    probe = rclpy.create_node('qos_probe', context=ros_context)
    topic = '/qos_probe/states'
    writer = probe.create_publisher(SwarmState, topic, qos.state_qos('realtime'))
    control, recording = [], []
    probe.create_subscription(SwarmState, topic, lambda m: control.append(m.step),
                              qos.state_qos('realtime'))
    probe.create_subscription(SwarmState, topic, lambda m: recording.append(m.step),
                              qos.recording_qos('realtime'))
    executor.add_node(probe)
    assert spin_until(executor, lambda: writer.get_subscription_count() == 2)
    ids, zeros = np.arange(3), np.zeros((3, 3))
    for step in range(40):   # nothing spins: the readers' callbacks are all stalled
        writer.publish(fill_swarm_state(SwarmState(), step, step / 40, ids, zeros, zeros,
                                        np.full(3, SwarmState.FLAG_ALIVE)))
    assert spin_until(executor, lambda: len(recording) == 40, timeout_s=5.0), recording
    spin_until(executor, lambda: False, timeout_s=0.2)
    assert recording == list(range(40))
    assert control == list(range(35, 40))   # the control loop wants only the newest
    assert qos.recording_qos('lockstep') is qos.LOCKSTEP_STATE
    probe.destroy_node()
