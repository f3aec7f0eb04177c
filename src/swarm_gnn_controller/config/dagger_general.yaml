# gnn_general, second stage: closed-loop data aggregation (DAgger) from gnn_general_bc.pt.
#   ros2 run swarm_gnn_controller dagger --config dagger_general.yaml \
#       --model gnn_general_bc.pt --demos general_train_s11.npz --out gnn_general.pt
# Every key is a field of swarm_gnn_controller.training.dagger.DaggerConfig; flags override this file.
expert: general          # the Boids rules the demonstrations came from (boids_general.yaml)
rounds: 6
episodes_per_round: 96   # procedural scenarios of the train seed range, a new block per round
seed_offset: 0
duration_s: 0.0          # 0: the scenarios' 15 s
shield: false            # the learner flies bare, so its own mistakes are what gets labelled
epochs_per_round: 4      # over every label aggregated so far
batch_size: 256
demo_batch_size: 64      # single-step demonstration windows per gradient step (no forgetting)
lr: 3.0e-4
lr_final: 3.0e-5         # cosine over all rounds
grad_clip: 1.0
workers: 2               # processes flying episodes (one torch thread each)
threads: 2               # torch threads for training between flights
seed: 0
