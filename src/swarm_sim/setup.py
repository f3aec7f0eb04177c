from glob import glob

from setuptools import find_packages, setup


package_name = 'swarm_sim'
DESCRIPTION = 'PyBullet Crazyflie swarm simulator, velocity PID, noise relay, metrics, bring-up.'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/config/missions', glob('config/missions/*.yaml')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/params', glob('config/params/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Swarm stack maintainers',
    maintainer_email='swarm-stack@example.com',
    description=DESCRIPTION,
    license='Apache-2.0',
    # colcon discovers the tests through this extra (setuptools dropped tests_require).
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sim_node = swarm_sim.ros.nodes.sim_node:main',
            'pid_node = swarm_sim.ros.nodes.pid_node:main',
            'noise_relay = swarm_sim.ros.nodes.noise_relay_node:main',
            'metrics_node = swarm_sim.ros.nodes.metrics_node:main',
            'markers_node = swarm_sim.ros.nodes.markers_node:main',
            'swarm_up = swarm_sim.tools.swarm_up:main',
            'inject = swarm_sim.tools.inject:main',
            'experiment = swarm_sim.tools.experiment:main',
            'flood = swarm_sim.tools.flood:main',
            'flight_video = swarm_sim.tools.video:main',
            'markers_view = swarm_sim.tools.markers_view:main',
            'drone_stack = swarm_sim.tools.drone_stack:main',
        ],
        # Node classes, for composing several in one process (swarm_sim.tools.bringup).
        'swarm_stack.nodes': [
            'swarm_sim.sim_node = swarm_sim.ros.nodes.sim_node:SimNode',
            'swarm_sim.pid_node = swarm_sim.ros.nodes.pid_node:PidNode',
            'swarm_sim.noise_relay = swarm_sim.ros.nodes.noise_relay_node:NoiseRelayNode',
            'swarm_sim.metrics_node = swarm_sim.ros.nodes.metrics_node:MetricsNode',
            'swarm_sim.markers_node = swarm_sim.ros.nodes.markers_node:MarkersNode',
        ],
    },
)
