# gnn_robust_mid (not shipped): as dagger_robust_fast.yaml, with the expert slowed by half as
# much under noise (slow_per_sigma 0.15) and train seeds from offset 7000; a point between
# gnn_robust (0.3) and gnn_robust_fast (0) on issue 29's trade-off (docs/noise.md).
#   ros2 run swarm_gnn_controller dagger --config dagger_robust_mid.yaml \
#       --model gnn_robust --out gnn_robust_mid.pt
# Every key is a field of swarm_gnn_controller.training.dagger.DaggerConfig; flags override this file.
expert: general_fast
rounds: 4
episodes_per_round: 96
seed_offset: 7000
noise_sigmas: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
filter: true
filter_motion: cv
uncertainty: true
size_per_sigma: 0.3
slow_per_sigma: 0.15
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
