# gnn_general, first stage (imitation of open-loop demonstrations; swarm_gnn_controller dagger
# then aggregates closed-loop labels): swarms of 3 to 12 boids of the general Boids preset (any
# approach direction, 0 to 3 obstacles), features in each drone's goal frame so that the
# policy is equivariant to rotations of the scene in the plane.
#   ros2 run boids_expert generate --preset general --steps 60 --trajectories 4096 --seed 11 \
#       --out general_train_s11.npz
#   ros2 run swarm_gnn_controller train --config train_general.yaml \
#       --data general_train_s11.npz --out gnn_general_bc.pt
# Every key is a field of swarm_gnn_controller.training.train.TrainConfig; flags override this file.
seed: 0
device: auto            # auto | cpu | cuda
threads: 2              # torch CPU threads
# A shortened Table 3.1 curriculum [prediction horizon, epochs]: 4096 trajectories instead of
# 2048, so each epoch sees twice the windows; DAgger then trains single-step on closed-loop
# labels.
curriculum: [[1, 30], [2, 15], [4, 8], [8, 4], [16, 2], [1, 30]]
windows_per_trajectory: 1
batch_size: 64
lr: 1.0e-3              # Adam, constant ...
lr_schedule: cosine_last_stage
lr_final: 1.0e-5        # ... then cosine-annealed to this over the last (single-step) stage
grad_clip: 1.0
noise_sigma: 0.0        # std of perception noise on the inputs [m, m/s]
val_fraction: 0.05      # trajectories held out for validation (per-epoch curve)
test_fraction: 0.05     # trajectories held out for the report's test metrics
# Graph and features
sensing_radius: 1.5     # boid -> boid edges below this distance [m] (= Boids neighbor_radius)
far_clip: 4.0           # goal/obstacle distances clipped here [m]
output: delta_velocity  # predict dv; p' = p + dt (v + dv), as the expert integrates
frame: goal             # every vector in the drone's goal frame: rotation-equivariant
rotate: false           # (no augmentation needed: the goal frame makes every direction alike)
heading_frame: false
# Network: edge MLPs 2 x 128 per edge kind, node decoder 2 x 64; sum and mean aggregation keep
# cohesion and alignment on one scale from 3 to 12 drones.
edge_hidden: [128, 128]
aggregate_hidden: []
node_hidden: [64, 64]
aggregation: sum_mean
