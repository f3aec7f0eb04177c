"""Several hosts on one machine: network namespaces joined by a bridge, and a lossy, slow link.

:class:`Hosts` builds the test network: a namespace per host, each with a veth link to a bridge
that lives in the first host's namespace (the simulator's), so nothing of it touches the
machine's own network. :func:`impair` puts ``tc netem`` on one host's link where the kernel has
it; this machine's kernel does not (no ``sch_netem``), so :class:`NetemRelay` does the same in
user space: the host's link becomes a pair of TAP devices and a relay between them that drops
and delays frames (loss probability, fixed delay), like netem's ``loss`` and ``delay``.

Run as a script it holds a network up for manual experiments::

    sudo python tests/netns.py --hosts 3 --impair 2 --delay-ms 50 --loss 0.1
"""

import argparse
from dataclasses import dataclass, field
import fcntl
import heapq
import os
from pathlib import Path
import random
import select
import shutil
import struct
import subprocess
import sys
import threading
import time


TUNSETIFF = 0x400454ca
IFF_TAP, IFF_NO_PI = 0x0002, 0x1000


def ip(*args, netns=None, check=True):
    """Run ``ip ARGS`` (in ``netns``); raise RuntimeError with its message on failure."""
    command = ['ip', *(['-n', netns] if netns else []), *args]
    result = subprocess.run(command, capture_output=True, text=True)
    if check and result.returncode:
        raise RuntimeError(f'{" ".join(command)}: {result.stderr.strip()}')
    return result


def unavailable():
    """Return why network namespaces cannot be used here, or None when they can."""
    if os.geteuid() != 0:
        return 'needs root (network namespaces, veth, bridge)'
    if not shutil.which('ip'):
        return 'needs iproute2 (the ip command)'
    name = f'swprobe{os.getpid()}'
    try:
        ip('netns', 'add', name)
    except RuntimeError as error:
        return f'cannot create a network namespace: {error}'
    ip('netns', 'del', name, check=False)
    return None


def open_tap(name):
    """Create TAP device ``name`` in this namespace; return its file descriptor."""
    fd = os.open('/dev/net/tun', os.O_RDWR)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack('16sH', name.encode(), IFF_TAP | IFF_NO_PI))
    return fd


class NetemRelay:
    """Userspace netem between two TAP devices: every frame is dropped with probability
    ``loss`` or delivered ``delay_s`` later, in both directions.

    Frames wait in a heap keyed by their due time; one thread moves them. Counters in
    ``stats`` (frames seen, dropped, delivered per direction).
    """

    def __init__(self, fd_a, fd_b, delay_s, loss, seed=0):
        self.fds = (fd_a, fd_b)
        self.delay_s = float(delay_s)
        self.loss = float(loss)
        self.random = random.Random(seed)
        self.stats = {'seen': 0, 'dropped': 0, 'delivered': 0}
        self._queue = []   # (due, sequence, out fd, frame)
        self._sequence = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=5.0)
        for fd in self.fds:
            os.close(fd)

    def _run(self):
        a, b = self.fds
        while not self._stop.is_set():
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, out, frame = heapq.heappop(self._queue)
                try:
                    os.write(out, frame)
                    self.stats['delivered'] += 1
                except OSError:
                    pass
            wait = min(0.05, self._queue[0][0] - now) if self._queue else 0.05
            readable, _, _ = select.select([a, b], [], [], max(wait, 0.0))
            for fd in readable:
                try:
                    frame = os.read(fd, 65536)
                except OSError:
                    continue
                self.stats['seen'] += 1
                if self.random.random() < self.loss:
                    self.stats['dropped'] += 1
                    continue
                self._sequence += 1
                heapq.heappush(self._queue, (time.monotonic() + self.delay_s, self._sequence,
                                             b if fd == a else a, frame))


@dataclass
class Hosts:
    """``n`` hosts (network namespaces) on one bridge; host 0 holds the bridge.

    Host k has address ``10.213.0.(10 + k)/24``. Use as a context manager: everything is
    deleted on exit, also after a failure.
    """

    n: int
    prefix: str = field(default_factory=lambda: f'sw{os.getpid() % 100000}')
    relays: list = field(default_factory=list)

    def name(self, k):
        """Return the namespace name of host ``k``."""
        return f'{self.prefix}h{k}'

    def address(self, k):
        return f'10.213.0.{10 + k}'

    def __enter__(self):
        try:
            self._build()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _build(self):
        hub = self.name(0)
        for k in range(self.n):
            ip('netns', 'add', self.name(k))
            ip('link', 'set', 'lo', 'up', netns=self.name(k))
        ip('link', 'add', 'br0', 'type', 'bridge', netns=hub)
        ip('addr', 'add', f'{self.address(0)}/24', 'dev', 'br0', netns=hub)
        ip('link', 'set', 'br0', 'up', netns=hub)
        ip('route', 'add', '224.0.0.0/4', 'dev', 'br0', netns=hub)
        for k in range(1, self.n):
            host, port = f'{self.prefix}v{k}', f'{self.prefix}p{k}'
            ip('link', 'add', host, 'netns', self.name(k), 'type', 'veth', 'peer', 'name',
               port, 'netns', hub)
            self._attach(k, host, port)

    def _attach(self, k, host_if, bridge_if):
        hub = self.name(0)
        ip('link', 'set', bridge_if, 'master', 'br0', netns=hub)
        ip('link', 'set', bridge_if, 'up', netns=hub)
        ip('addr', 'add', f'{self.address(k)}/24', 'dev', host_if, netns=self.name(k))
        ip('link', 'set', host_if, 'up', netns=self.name(k))
        ip('route', 'add', '224.0.0.0/4', 'dev', host_if, netns=self.name(k))

    def impair(self, k, delay_s, loss, seed=0):
        """Give host ``k``'s link ``delay_s`` of delay and ``loss`` probability, each way.

        Uses ``tc netem`` where the kernel has it, else replaces the link with two TAP
        devices and a :class:`NetemRelay`. Returns 'tc netem' or 'userspace netem'.
        """
        host, port = f'{self.prefix}v{k}', f'{self.prefix}p{k}'
        netem = subprocess.run(
            ['ip', 'netns', 'exec', self.name(k), 'tc', 'qdisc', 'add', 'dev', host, 'root',
             'netem', 'delay', f'{delay_s * 1000:g}ms', 'loss', f'{loss * 100:g}%'],
            capture_output=True, text=True)
        if netem.returncode == 0:
            subprocess.run(['ip', 'netns', 'exec', self.name(0), 'tc', 'qdisc', 'add', 'dev',
                            port, 'root', 'netem', 'delay', f'{delay_s * 1000:g}ms', 'loss',
                            f'{loss * 100:g}%'], check=True, capture_output=True)
            return 'tc netem'
        ip('link', 'del', host, netns=self.name(k))   # its veth peer goes with it
        tap_host, tap_port = f'{self.prefix}t{k}', f'{self.prefix}q{k}'
        fd_host, fd_port = open_tap(tap_host), open_tap(tap_port)
        ip('link', 'set', tap_host, 'netns', self.name(k))
        ip('link', 'set', tap_port, 'netns', self.name(0))
        self._attach(k, tap_host, tap_port)
        self.relays.append(NetemRelay(fd_host, fd_port, delay_s, loss, seed).start())
        return 'userspace netem'

    def exec_prefix(self, k):
        """Return the argv prefix that runs a command on host ``k``."""
        return ['ip', 'netns', 'exec', self.name(k)]

    def __exit__(self, *exc):
        for relay in self.relays:
            relay.stop()
        for k in range(self.n):
            ip('netns', 'del', self.name(k), check=False)
        return False


LOSSY_LINKS_PROFILE = Path(__file__).resolve().parents[1] / 'config/fastdds/lossy_links.xml'


def fly_across(hosts, out, placement, lossy_profile=False, duration=None, timeout=300,
               clock='lockstep'):
    """Fly the demo scenario across ``hosts``; return (summary, positions).

    ``placement`` lists (glob, host): the nodes whose name matches run on that host (the first
    match wins); the others, with ``swarm_up``, on host 0. Discovery by multicast on the
    subnet, UDP only (shared memory would bypass the links); ``lossy_profile`` adds the Fast
    DDS timing for lossy links; ``duration`` [s], the scenario's when None; ``clock``:
    ``lockstep`` (every step waits for every drone's command, across the links too) or
    ``realtime``. Raises RuntimeError with swarm_up's error when it fails.
    """
    import json

    import numpy as np

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    if lossy_profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(LOSSY_LINKS_PROFILE)
    prefixes = []
    for glob, k in placement:
        prefixes += ['--prefix', f'{glob}={" ".join(hosts.exec_prefix(k))}']
    command = [*hosts.exec_prefix(0), shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up',
               '--quiet', '--output', str(out), '--clock', clock, '--controller', 'gnn',
               *prefixes, *(['--duration', str(duration)] if duration else [])]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=timeout)
    if result.returncode:
        raise RuntimeError(f'swarm_up failed: {result.stderr[-3000:]}')
    summary = json.loads((Path(out) / 'summary.json').read_text())
    return summary, np.load(Path(out) / 'states.npz')['position']


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--hosts', type=int, default=3)
    parser.add_argument('--impair', type=int, default=None, help='host whose link to impair')
    parser.add_argument('--delay-ms', type=float, default=50.0)
    parser.add_argument('--loss', type=float, default=0.1)
    args = parser.parse_args(argv)
    reason = unavailable()
    if reason:
        print(f'error: {reason}', file=sys.stderr)
        return 2
    with Hosts(args.hosts) as hosts:
        if args.impair is not None:
            print(hosts.impair(args.impair, args.delay_ms / 1000, args.loss))
        print('hosts:', ', '.join(hosts.name(k) for k in range(args.hosts)), '(Ctrl-C ends)')
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == '__main__':
    sys.exit(main())
