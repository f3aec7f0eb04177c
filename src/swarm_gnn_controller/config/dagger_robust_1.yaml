# gnn_robust (the model for noisy perception, docs/noise.md), first stage: privileged-expert
# DAgger from gnn_general_fast. The learner flies on noisy, Kalman-filtered, shielded views at
# sigma 0-1; the labels are the general_fast expert's commands from the true state, with its
# boid size grown by 0.4 m per metre of sigma (0.82 m at sigma 0.8) so that a noisy swarm is
# kept wider apart. The model gains the filter's uncertainty per neighbour as an input.
#   ros2 run swarm_gnn_controller dagger --config dagger_robust_1.yaml \
#       --model gnn_general_fast --out gnn_robust_1.pt
# Every key is a field of swarm_gnn_controller.training.dagger.DaggerConfig; flags override this file.
expert: general_fast
rounds: 4
episodes_per_round: 96         # 16 per sigma, the sigmas taking turns
seed_offset: 1000              # train seeds gnn_general_fast's own DAgger (0-671) did not fly
noise_sigmas: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
filter: true
uncertainty: true
size_per_sigma: 0.4
slow_per_sigma: 0.0
shield: true
safety: {handover_radius: 0.0}  # this stage flew before the shield's hand-over existed
epochs_per_round: 4
batch_size: 256
demo_batch_size: 0
lr: 1.0e-4                     # fine-tuning: a third of gnn_general_fast's DAgger rate
lr_final: 1.0e-5
grad_clip: 1.0
workers: 2
threads: 2
seed: 0
