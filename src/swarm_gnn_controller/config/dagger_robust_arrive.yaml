# gnn_robust_arrive (issue 29), stage 1 of 2: privileged-expert DAgger from gnn_robust
# (dagger_robust_2.yaml) whose expert arrives in time. Under noise gnn_robust is late, not
# stuck: at sigma 0.8 in the deployment scenario its swarm has 2.9 of 5 drones in the goal's
# tolerance when the episode ends (12 s), 3.7 at 15 s and 4.7 at 20 s (docs/noise.md). Its
# expert, widened by 0.3 m and slowed by 0.3 m/s per m of sigma, has all five there only at
# 12 s even flying on the truth. This expert keeps its speed (slow_per_sigma 0) and widens the
# swarm on the way only: within 1 m of the goal its boid size hands over to the noise-free one
# (size_handover_radius, goal_size_per_sigma 0), back to the wide one by 2 m; on the truth it
# has all five in the tolerance by 8 s. Stage 2 (dagger_robust_arrive_2.yaml) halves the
# widening. Train seeds from offset 8000 (no earlier stage flew them).
#   ros2 run swarm_gnn_controller dagger --config dagger_robust_arrive.yaml \
#       --model gnn_robust --out gnn_robust_arrive_1.pt
# Every key is a field of swarm_gnn_controller.training.dagger.DaggerConfig; flags override this file.
expert: general_fast
rounds: 4
episodes_per_round: 96
seed_offset: 8000
noise_sigmas: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
filter: true
filter_motion: cv
uncertainty: true
size_per_sigma: 0.3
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
