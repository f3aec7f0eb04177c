"""Reynolds Boids expert: the model, its presets, the demonstration generator, the baseline node.

:data:`CONTROLLER` declares the baseline controller to the bring-up (entry point
``swarm_stack.controllers``, see ``swarm_sim.tools.plugins``).
"""

#: The controller kind of ``swarm_up --controller boids``.
CONTROLLER = {'package': 'boids_expert', 'executable': 'boids_controller',
              'model_param': 'preset', 'default_model': 'default'}
