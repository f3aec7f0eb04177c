"""SwarmNet-style GNN controller: model, policy, controller node; ``training/`` trains it.

:data:`CONTROLLER` declares the controller to the bring-up (entry point
``swarm_stack.controllers``, see ``swarm_sim.tools.plugins``).
"""

#: The controller kind of ``swarm_up --controller gnn``.
CONTROLLER = {'package': 'swarm_gnn_controller', 'executable': 'gnn_controller',
              'model_param': 'model', 'default_model': 'gnn_general_fast',
              'noise_model': 'gnn_robust_arrive', 'shield': True}
