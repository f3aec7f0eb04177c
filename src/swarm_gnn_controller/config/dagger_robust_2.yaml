# gnn_robust, second stage: privileged-expert DAgger from the first stage (dagger_robust_1.yaml)
# with the shield as it flies now (the hand-over near the goal on), and labels that keep a
# noisy swarm a little wider apart (boid size + 0.3 m per metre of sigma) and slower (max
# speed - 0.3 m/s per metre of sigma) than the noise-free expert.
#   ros2 run swarm_gnn_controller dagger --config dagger_robust_2.yaml \
#       --model gnn_robust_1.pt --out gnn_robust.pt
# Every key is a field of swarm_gnn_controller.training.dagger.DaggerConfig; flags override this file.
expert: general_fast
rounds: 4
episodes_per_round: 96
seed_offset: 3000              # train seeds neither gnn_general_fast nor stage 1 flew
noise_sigmas: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
filter: true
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
