"""The discovery profile swarm_up writes for one process per node (no ROS needed)."""

import xml.etree.ElementTree as ET

from swarm_sim.tools.bringup import discovery_environment, LOCALHOST_PEERS


NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_localhost_discovery_gets_a_profile_with_room_for_every_participant(tmp_path):
    env, note = discovery_environment(63, tmp_path, environ={
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.7;'})
    assert note == ''
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    root = ET.parse(env['FASTRTPS_DEFAULT_PROFILES_FILE']).getroot()
    assert root.find('.//f:maxInitialPeersRange', NS).text == str(63 + 16)
    assert [t.text for t in root.findall('.//f:transport_descriptor/f:type', NS)] == ['UDPv4']
    peers = [a.text for a in root.findall('.//f:initialPeersList//f:address', NS)]
    assert peers == ['127.0.0.1', '10.0.0.7']
    # no multicast locator: LOCALHOST stays on this machine
    assert root.find('.//f:metatrafficMulticastLocatorList', NS) is None
    assert root.find('.//f:participant', NS).get('is_default_profile') == 'true'


def test_an_unset_range_is_localhost_and_a_small_graph_gets_at_least_rmws_range(tmp_path):
    env, _ = discovery_environment(5, tmp_path, environ={})
    root = ET.parse(env['FASTRTPS_DEFAULT_PROFILES_FILE']).getroot()
    assert int(root.find('.//f:maxInitialPeersRange', NS).text) == LOCALHOST_PEERS


def test_the_users_own_discovery_is_left_alone_with_a_warning_when_it_is_too_small(tmp_path):
    assert discovery_environment(63, tmp_path, environ={
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}) == ({}, '')
    env, note = discovery_environment(63, tmp_path, environ={
        'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml'})
    assert env == {} and note.startswith('warning: 63 participants')
    assert discovery_environment(18, tmp_path, environ={
        'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}) == ({}, '')
    assert not list(tmp_path.iterdir())   # wrote nothing
