# gnn_robust_imm: a third stage of privileged-expert DAgger from gnn_robust
# (dagger_robust_2.yaml) with the interacting multiple model filter in place of the
# constant-velocity one, so the uncertainty input the learner sees is the one it flies with
# (issue 29). Everything else as stage 2.
#   ros2 run swarm_gnn_controller dagger --config dagger_robust_imm.yaml \
#       --model gnn_robust --out gnn_robust_imm.pt
# Every key is a field of swarm_gnn_controller.training.dagger.DaggerConfig; flags override this file.
expert: general_fast
rounds: 4
episodes_per_round: 96
seed_offset: 5000              # train seeds none of gnn_general_fast, stage 1 or stage 2 flew
noise_sigmas: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
filter: true
filter_motion: imm             # the interacting multiple model filter (swarm_sim.core.perception)
uncertainty: true
size_per_sigma: 0.3
slow_per_sigma: 0.3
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
