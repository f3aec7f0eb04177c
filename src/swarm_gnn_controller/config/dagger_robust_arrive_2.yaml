# gnn_robust_arrive (issue 29, docs/noise.md), stage 2 of 2: privileged-expert DAgger from
# stage 1 (dagger_robust_arrive.yaml, which explains the expert) with half its widening on
# the way to the goal (size_per_sigma 0.15 instead of 0.3; the hand-over near the goal as
# there): labels that ask for more speed. Train seeds from offset 9000.
#   ros2 run swarm_gnn_controller dagger --config dagger_robust_arrive_2.yaml \
#       --model gnn_robust_arrive_1.pt --out gnn_robust_arrive.pt
# Every key is a field of swarm_gnn_controller.training.dagger.DaggerConfig; flags override this file.
expert: general_fast
rounds: 4
episodes_per_round: 96
seed_offset: 9000
noise_sigmas: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
filter: true
filter_motion: cv
uncertainty: true
size_per_sigma: 0.15
slow_per_sigma: 0.0
size_handover_radius: 1.0
goal_size_per_sigma: 0.0
shield: true                   # swarm_sim.core.safety.SafetyParams() as shipped
epochs_per_round: 4
batch_size: 256
demo_batch_size: 0
lr: 1.0e-4
lr_final: 1.0e-5
grad_clip: 1.0
workers: 2
threads: 2
seed: 0
