# gnn_robust_fast (not shipped): a third stage of privileged-expert DAgger from gnn_robust
# (dagger_robust_2.yaml) whose expert keeps its speed under noise (slow_per_sigma 0 instead of
# 0.3; the swarm still widens by 0.3 m per m of sigma), to see whether arriving sooner moves
# the trade-off of issue 29 (docs/noise.md). Everything else as dagger_robust_imm.yaml, with
# the constant-velocity filter and train seeds from offset 6000.
#   ros2 run swarm_gnn_controller dagger --config dagger_robust_fast.yaml \
#       --model gnn_robust --out gnn_robust_fast.pt
# Every key is a field of swarm_gnn_controller.training.dagger.DaggerConfig; flags override this file.
expert: general_fast
rounds: 4
episodes_per_round: 96
seed_offset: 6000
noise_sigmas: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
filter: true
filter_motion: cv
uncertainty: true
size_per_sigma: 0.3
slow_per_sigma: 0.0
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
