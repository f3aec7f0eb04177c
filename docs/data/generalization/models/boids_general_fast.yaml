# The expert of gnn_general_fast (docs/generalization.md): the general preset at 1.5 m/s.
# Generate with: ros2 run boids_expert generate --config docs/data/generalization/models/boids_general_fast.yaml
extends: general

boids:
  # 1.5 m/s (the controller node's max_speed) instead of 1.0; chosen on 60 tune episodes
  # (seeds 2,000,000-2,000,059) and the deployment scenario, see docs/generalization.md.
  max_speed: 1.5
