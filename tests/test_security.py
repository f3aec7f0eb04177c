"""Isolation and access control: what the stack's defaults and the Fast DDS build allow.

- The environment of scripts/lib/env.sh keeps discovery on this machine (LOCALHOST) and claims a
  ROS_DOMAIN_ID no other run holds.
- The Fast DDS of the ROS 2 wheels has no DDS Security: its library holds none of the builtin
  plugins, and a node asked to start in a keystore enclave refuses with the rmw's message. When
  a later wheel gains security these tests fail: then docs/security.md's SROS2 recipe can run
  here, and the tests should be turned into a secured flight.
- config/sros2/policy.xml is what scripts/sros2_policy.py derives from the nodes themselves,
  and it is least privilege (each drone's nodes reach only their own drone's topics).
"""

import os
from pathlib import Path
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest


ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / 'config' / 'sros2' / 'policy.xml'
# String literals and class names that a Fast DDS built with -DSECURITY=ON carries: the names
# its SecurityPluginFactory matches (builtin.*) and its builtin plugin classes.
SECURITY_MARKERS = (b'builtin.PKI-DH', b'builtin.Access-Permissions', b'builtin.AES-GCM-GMAC',
                    b'PKIDH', b'AESGCMGMAC', b'SecurityManager')
NO_SECURITY_MESSAGE = "This Fast DDS version doesn't have the security libraries"
N_DRONES = 5


def bash(script, **env):
    """Run ``script`` in bash at the repository root; return its stdout (asserts success)."""
    result = subprocess.run(['bash', '-c', script], cwd=ROOT, capture_output=True, text=True,
                            timeout=20, env={**os.environ, **env})
    assert result.returncode == 0, result.stderr
    return result.stdout


# swarm_prepare with its installing and building steps stubbed: what is left is the environment
# it exports.
PREPARE_ENV_ONLY = '''
. scripts/lib/env.sh
for step in swarm_setup_venv swarm_activate swarm_install_ros2_standin swarm_build \\
    swarm_source_install; do eval "$step() { :; }"; done
swarm_prepare
'''


def test_env_keeps_discovery_on_localhost_unless_opened_on_purpose():
    script = 'unset ROS_AUTOMATIC_DISCOVERY_RANGE\n' + PREPARE_ENV_ONLY + \
        'echo "$ROS_AUTOMATIC_DISCOVERY_RANGE"'
    assert bash(script).strip() == 'LOCALHOST'
    # The documented way to open it for a multi-machine swarm is kept as given.
    opened = bash(PREPARE_ENV_ONLY + 'echo "$ROS_AUTOMATIC_DISCOVERY_RANGE"',
                  ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    assert opened.strip() == 'SUBNET'


def test_env_claims_a_domain_id_that_a_second_run_does_not_get():
    # Two shells alive at the same time: the second never gets the first one's domain.
    script = '''
. scripts/lib/env.sh
swarm_claim_domain_id
first=$ROS_DOMAIN_ID
second=$(. scripts/lib/env.sh; swarm_claim_domain_id; echo "$ROS_DOMAIN_ID")
echo "$first $second"
'''
    first, second = map(int, bash(script).split())
    assert 1 <= first <= 100 and 1 <= second <= 100
    assert first != second


def loaded_fast_dds_library():
    """Return the path of the Fast DDS library that a node of this environment maps."""
    probe = '''
import rclpy
from rclpy.context import Context
context = Context()
rclpy.init(context=context, args=[])
node = rclpy.create_node('security_probe', context=context)
print(open('/proc/self/maps').read())
node.destroy_node()
rclpy.try_shutdown(context=context)
'''
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            timeout=20, env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'})
    assert result.returncode == 0, result.stderr
    paths = set(re.findall(r'(/\S*/lib(?:fastrtps|fastdds)\.so[.\d]*)$', result.stdout, re.M))
    assert len(paths) == 1, f'expected one Fast DDS library mapped by a node, found {paths}'
    return Path(paths.pop())


pytestmark = pytest.mark.xdist_group('security')   # the module's fixture, found once


@pytest.fixture(scope='module')
def fast_dds_library():
    path = loaded_fast_dds_library()
    if str(path).startswith('/opt/ros/'):
        pytest.skip(f'{path} comes from a full ROS install, which has DDS Security: these '
                    'checks are about the PyPI wheels')
    return path


def test_fast_dds_library_has_no_security_plugins(fast_dds_library):
    data = fast_dds_library.read_bytes()
    # The same file is the one that knows it has no security (it drops security parameters
    # received from other participants with this message).
    assert b'but security is disabled' in data, fast_dds_library
    found = [marker.decode() for marker in SECURITY_MARKERS if marker in data]
    assert not found, (f'{fast_dds_library} now holds DDS Security ({found}): SROS2 can run '
                       'with these wheels; update docs/security.md and these tests')


@pytest.fixture
def keystore(tmp_path):
    """A keystore layout with the enclave /swarm/drone0/pid (no keys: nothing can use them)."""
    (tmp_path / 'enclaves' / 'swarm' / 'drone0' / 'pid').mkdir(parents=True)
    return tmp_path


def start_pid_node(keystore, enclave, strategy):
    """Start drone 0's real PID node with security on; return the finished process."""
    from swarm_sim.tools.bringup import executable_path

    command = [executable_path('swarm_sim', 'pid_node'), '--ros-args', '-r', '__ns:=/drone0',
               '--enclave', enclave]
    env = {**os.environ, 'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_STRATEGY': strategy,
           'ROS_SECURITY_KEYSTORE': str(keystore), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}
    try:
        return subprocess.run(command, capture_output=True, text=True, timeout=15, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail(f'the PID node started with security ({strategy}, enclave {enclave}) '
                    'instead of refusing: these wheels may have DDS Security now')


@pytest.mark.parametrize('strategy', ['Enforce', 'Permissive'])
def test_node_in_a_keystore_enclave_refuses_to_start(fast_dds_library, keystore, strategy):
    # rcl finds the enclave and hands it to the rmw, which has no security to use it with. A
    # Fast DDS with security would say "couldn't find all security files!" here instead.
    result = start_pid_node(keystore, '/swarm/drone0/pid', strategy)
    assert result.returncode != 0
    assert 'Found security directory' in result.stderr, result.stderr
    assert NO_SECURITY_MESSAGE in result.stderr, result.stderr


def test_enforce_refuses_a_node_without_an_enclave(fast_dds_library, keystore):
    result = start_pid_node(keystore, '/swarm/drone9/pid', 'Enforce')
    assert result.returncode != 0
    assert "SECURITY ERROR: directory '" in result.stderr, result.stderr
    assert 'enclaves/swarm/drone9/pid' in result.stderr


def test_committed_policy_is_what_the_nodes_need():
    # Creates every node of the graph (both controllers) and asks the ROS graph what each one
    # publishes, subscribes, serves and calls: the policy cannot drift from the code.
    result = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'sros2_policy.py'), '--drones', str(N_DRONES),
         '--check', str(POLICY)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]


def load_policy():
    """Return ``{enclave: {'publish'|'subscribe'|'reply'|'request': {fully qualified names}}}``."""
    root = ET.parse(POLICY).getroot()
    assert root.tag == 'policy' and root.get('version') == '0.2.0'
    (enclaves,) = root.findall('enclaves')
    policy = {}
    for enclave in enclaves.findall('enclave'):
        rights = {kind: set() for kind in ('publish', 'subscribe', 'reply', 'request')}
        for profile in enclave.findall('profiles/profile'):
            ns, node = profile.get('ns'), profile.get('node')
            assert ns.startswith('/') and node
            for group in profile:
                assert group.tag in ('topics', 'services'), group.tag
                assert set(group.attrib.values()) == {'ALLOW'}, group.attrib
                for name in (item.text for item in group):
                    assert name and '*' not in name, name   # explicit names only
                    if name.startswith('~/'):
                        name = f'{ns.rstrip("/")}/{node}/{name[2:]}'
                    for kind in group.attrib:
                        rights[kind].add(name)
        assert enclave.get('path') not in policy
        policy[enclave.get('path')] = rights
    return policy


def publishers(policy, topic):
    return {path for path, rights in policy.items()
            if topic in rights['publish'] and path != '/swarm/composed'}


def test_policy_gives_each_topic_only_its_writer():
    policy = load_policy()
    per_drone = ('noise_relay', 'controller', 'pid')
    expected = {'/swarm/sim', '/swarm/metrics', '/swarm/swarm_up', '/swarm/inject',
                '/swarm/composed'} | {f'/swarm/drone{i}/{role}' for i in range(N_DRONES)
                                      for role in per_drone}
    assert set(policy) == expected
    for topic in ('/clock', '/swarm/states', '/swarm/world', '/swarm/events'):
        assert publishers(policy, topic) == {'/swarm/sim'}, topic
    assert publishers(policy, '/swarm/metrics') == {'/swarm/metrics'}
    for i in range(N_DRONES):
        own = f'/swarm/drone{i}'
        assert publishers(policy, f'/drone{i}/odom') == {'/swarm/sim'}
        assert publishers(policy, f'/drone{i}/observed_states') == {f'{own}/noise_relay'}
        assert publishers(policy, f'/drone{i}/observed_world') == {f'{own}/noise_relay'}
        assert publishers(policy, f'/drone{i}/cmd_vel') == {f'{own}/controller'}
        assert publishers(policy, f'/drone{i}/motor_rpm') == {f'{own}/pid'}
        # A drone's nodes touch no other drone's topics.
        for role in per_drone:
            rights = policy[f'{own}/{role}']
            names = set().union(*rights.values())
            assert not any(re.match(rf'/drone(?!{i}/)\d+/', name) for name in names), names
        # Only inject may change a relay's noise from outside.
        setter = f'/drone{i}/noise_relay/set_parameters'
        callers = {path for path, rights in policy.items() if setter in rights['request']}
        assert callers == {'/swarm/inject'}
    assert policy['/swarm/swarm_up']['publish'] == {'/rosout', '/parameter_events'}
    # The composed process holds exactly the rights of the processes it replaces.
    composed = policy['/swarm/composed']
    for path, rights in policy.items():
        if path not in ('/swarm/composed', '/swarm/inject'):
            for kind, names in rights.items():
                assert names <= composed[kind], (path, kind)
