"""Bounded teardown: a step that blocks is left behind with a warning, and the process exits.

rclpy has known shutdown deadlocks (seen: ``rclpy.try_shutdown()`` waiting forever on a lock in
``Context._logging_fini`` after a 20-drone flight). A node whose rclpy shutdown never returns
is made here by replacing ``rclpy.try_shutdown`` in its process before it starts.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import pytest

from swarm_sim.ros.lifecycle import Teardown


def test_a_step_that_blocks_is_named_and_left_behind_and_the_next_steps_run():
    warnings, ran = [], []
    never = threading.Event()
    teardown = Teardown(deadline_s=0.3, warn=warnings.append)
    start = time.monotonic()
    assert teardown.run('stuck step', never.wait) is False
    assert 0.3 <= time.monotonic() - start < 2.0
    assert teardown.run('next step', lambda: ran.append(1)) is True
    assert ran == [1] and teardown.blocked == ['stuck step']
    assert warnings == ['warning: stuck step did not finish within 0.3 s; going on without it']
    never.set()


def test_a_step_that_raises_is_reported_not_raised():
    warnings = []
    teardown = Teardown(deadline_s=1.0, warn=warnings.append)

    def broken():
        raise RuntimeError('context already shut down')

    assert teardown.run('rclpy shutdown', broken) is True
    assert not teardown.blocked and teardown.failed[0][0] == 'rclpy shutdown'
    assert warnings == ["warning: rclpy shutdown failed: RuntimeError('context already shut "
                        "down')"]
    assert teardown.exit(3) == 3   # nothing blocked: an ordinary return


def test_a_signal_during_teardown_cuts_the_deadline_to_one_second():
    signalled = threading.Event()
    teardown = Teardown(deadline_s=30.0, warn=lambda text: None, urgent=signalled.is_set,
                        urgent_deadline_s=0.2)
    threading.Timer(0.2, signalled.set).start()
    start = time.monotonic()
    assert teardown.run('stuck step', threading.Event().wait) is False
    assert time.monotonic() - start < 2.0


#: A node process whose rclpy shutdown never returns, with a 1 s teardown deadline.
STUCK_NODE = '''
import sys, threading, rclpy
rclpy.try_shutdown = lambda *args, **kwargs: threading.Event().wait()
from swarm_sim.ros import lifecycle
lifecycle.TEARDOWN_DEADLINE_S = 1.0
from swarm_sim.ros.nodes.pid_node import main
print('starting', flush=True)
sys.exit(main(['pid_node', '--ros-args', '-r', '__ns:=/drone7']))
'''


@pytest.mark.timeout(120)
def test_node_whose_rclpy_shutdown_never_returns_exits_within_the_deadline(tmp_path):
    log = tmp_path / 'node.log'
    with open(log, 'w') as stream:
        process = subprocess.Popen([sys.executable, '-c', STUCK_NODE], stdout=stream,
                                   stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while 'starting' not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(2.0)   # into its spin loop
        process.send_signal(signal.SIGINT)
        stopped = time.monotonic()
        process.wait(timeout=20)
        took = time.monotonic() - stopped
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    output = Path(log).read_text()
    assert process.returncode == 0, output
    assert 'warning: rclpy shutdown did not finish within 1 s; going on without it' in output
    assert took < 6.0, (took, output)   # the 1 s deadline, not forever
    assert 'Traceback' not in output, output
    with pytest.raises(ProcessLookupError):
        os.kill(process.pid, 0)


GIL_HOLDER = '''
import ctypes
from swarm_sim.ros.lifecycle import Teardown

teardown = Teardown(deadline_s=0.5)
teardown.arm_backstop(2.0)
print('blocking', flush=True)
# libc's sleep through ctypes.PyDLL keeps the GIL, as Fast DDS's spin in rclpy's node
# destruction did: the deadline's thread.join never wakes again.
teardown.run('holds the GIL', lambda: ctypes.PyDLL(None).sleep(60))
print('not reached', flush=True)
'''


def test_a_step_that_blocks_holding_the_gil_is_ended_by_the_kernel_backstop():
    # SIGALRM can only come from the backstop; the step would hold the GIL for 60 s (and the
    # subprocess timeout is 30 s), so no wall-clock bound is needed to tell them apart.
    result = subprocess.run([sys.executable, '-c', GIL_HOLDER], capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == -signal.SIGALRM, (result.returncode, result.stderr)
    assert 'blocking' in result.stdout and 'not reached' not in result.stdout


def test_a_teardown_that_ends_disarms_its_backstop():
    teardown = Teardown(deadline_s=1.0)
    teardown.arm_backstop(1.0)
    assert teardown.run('quick', lambda: None)
    assert teardown.exit(0) == 0
    assert signal.alarm(0) == 0   # nothing left pending
