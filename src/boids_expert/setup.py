from glob import glob

from setuptools import find_packages, setup


package_name = 'boids_expert'
DESCRIPTION = 'Reynolds Boids expert: demonstrations, plots, Boids baseline controller.'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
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
            'generate = boids_expert.generate:main',
            'plot = boids_expert.plot:main',
            'boids_controller = boids_expert.controller_node:main',
        ],
        # Node classes, for composing several in one process (swarm_sim.tools.bringup).
        # The controller kind, for swarm_up --controller boids (swarm_sim.tools.plugins).
        'swarm_stack.controllers': [
            'boids = boids_expert:CONTROLLER',
        ],
        'swarm_stack.nodes': [
            'boids_expert.boids_controller = boids_expert.controller_node:BoidsControllerNode',
        ],
        # ROS-free policies, for the in-process runner (swarm_sim.core.episode).
        'swarm_stack.policies': [
            'boids = boids_expert.policy:make_policy',
        ],
    },
)
