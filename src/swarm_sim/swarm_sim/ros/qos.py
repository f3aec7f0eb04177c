"""QoS profiles of the swarm stack, named for what the data is. Defined here once."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)


#: High-rate state in real-time mode: the newest sample matters, a lost one is replaced soon.
SENSOR_STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=5,
    reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)

#: Lockstep traffic: every step's sample must arrive, in order. The depth lets a reader that
#: is not part of the handshake (metrics, the bring-up's recorder) fall 1000 samples behind
#: losslessly: at 100 a loaded 2-core machine once lost 41 states of a recorded run.
LOCKSTEP_STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: Real-time readers that keep every state but are not in the control loop (the bring-up's
#: supervisor, metrics): the sensor samples, with a history deep enough that a stall of the
#: reader's executor loses none. At depth 5 (125 ms at 40 Hz) the supervisor lost 7 states
#: while a restarted controller imported torch on a loaded 2-core machine (twice in fresh
#: clones, 2026-12-18); a best-effort reader's depth does not slow the writer.
RECORDED_SENSOR_STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)

#: Commands (velocity setpoints, rotor speeds) in both clock modes.
COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: The world description: published once, kept for late joiners (latched).
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: ``/swarm/world``: latched, and every version kept, so that a late reader of a world a command
#: changed still gets the version each state names (SwarmState.world_version).
WORLD = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Readers of a latched topic: the same, with room for a burst from other writers (garbage
#: on the topic) not to evict the one good sample before the callback takes it.
LATCHED_READER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Readers of /swarm/ready: every node's latched announcement, a burst of 3N of them when the
#: reader joins late, all kept until the callbacks take them.
READY_READER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Discrete events and metrics: few, all of them wanted.
EVENTS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: /clock as published by the simulator (rclpy's time source subscribes best effort).
CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def state_qos(clock_mode):
    """Return the QoS of state topics for a clock mode ('lockstep' or 'realtime')."""
    return LOCKSTEP_STATE if clock_mode == 'lockstep' else SENSOR_STATE


def recording_qos(clock_mode):
    """Return the QoS of a state reader that keeps every sample but takes no part in control."""
    return LOCKSTEP_STATE if clock_mode == 'lockstep' else RECORDED_SENSOR_STATE
