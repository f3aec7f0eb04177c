# gnn_noise: as gnn_clean, with Gaussian perception noise sigma 0.1 (thesis Ch. 4.3).
#   ros2 run swarm_gnn_controller train --config train_noise.yaml \
#       --data train_n5_s1.npz --out gnn_noise.pt
# Every key is a field of swarm_gnn_controller.training.train.TrainConfig; flags override this file.
seed: 0
device: auto            # auto | cpu | cuda
threads: 2              # torch CPU threads
# Table 3.1 curriculum, [prediction horizon, epochs]. One epoch draws windows_per_trajectory
# random windows of the stage's horizon from every training trajectory.
curriculum: [[1, 80], [2, 40], [4, 20], [8, 10], [16, 5], [1, 160]]
windows_per_trajectory: 1
batch_size: 64
lr: 1.0e-3              # Adam, constant ...
lr_schedule: cosine_last_stage
lr_final: 1.0e-5        # ... then cosine-annealed to this over the last (single-step) stage
grad_clip: 1.0
noise_sigma: 0.1        # std of perception noise on the inputs [m, m/s]
val_fraction: 0.1       # trajectories held out for validation (per-epoch curve)
test_fraction: 0.1      # trajectories held out for the report's test metrics
# Graph and features
sensing_radius: 1.5     # boid -> boid edges below this distance [m] (= Boids neighbor_radius)
far_clip: 4.0           # goal/obstacle distances clipped here [m]
output: delta_velocity  # predict dv; p' = p + dt (v + dv), as the expert integrates
rotate: false           # random rotation of each training window about z
heading_frame: false    # goal/obstacle offsets in the heading frame too (measured: no gain)
# Network: edge MLPs 2 x 128 per edge kind, node decoder 2 x 64 (about 66k parameters)
edge_hidden: [128, 128]
aggregate_hidden: []
node_hidden: [64, 64]
aggregation: sum        # Eq. 2.10; sum_mean adds the neighbour mean
