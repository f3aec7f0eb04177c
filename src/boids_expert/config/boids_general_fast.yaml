# Boids expert of gnn_general_fast, the default learned controller (docs/generalization.md):
# the general preset (any approach direction, 0-3 obstacles, 3-12 boids) flown at 1.5 m/s,
# the controller node's max_speed, instead of the default preset's 1.0 m/s. Only the key
# below differs from the general preset.
extends: general

boids:
  # Chosen on 60 tune episodes (seeds 2,000,000-2,000,059) and the deployment scenario
  # (reward 40.0 against 31.1 at 1.0 m/s), see docs/generalization.md.
  max_speed: 1.5
