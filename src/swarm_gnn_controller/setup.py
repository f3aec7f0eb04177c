from glob import glob

from setuptools import find_packages, setup


package_name = 'swarm_gnn_controller'
DESCRIPTION = 'SwarmNet GNN controller: imitation training, evaluation, controller node.'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/models', glob('models/*')),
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
            'train = swarm_gnn_controller.training.train:main',
            'evaluate = swarm_gnn_controller.training.evaluate:main',
            'train_rl = swarm_gnn_controller.training.train_rl:main',
            'dagger = swarm_gnn_controller.training.dagger:main',
            'gnn_controller = swarm_gnn_controller.controller_node:main',
        ],
        # Node classes, for composing several in one process (swarm_sim.tools.bringup).
        # The controller kind, for swarm_up --controller gnn (swarm_sim.tools.plugins).
        'swarm_stack.controllers': [
            'gnn = swarm_gnn_controller:CONTROLLER',
        ],
        'swarm_stack.nodes': [
            'swarm_gnn_controller.gnn_controller = '
            'swarm_gnn_controller.controller_node:GnnControllerNode',
        ],
        # ROS-free policies, for the in-process runner (swarm_sim.core.episode).
        'swarm_stack.policies': [
            'gnn = swarm_gnn_controller.policy:GnnPolicy.from_checkpoint',
        ],
    },
)
