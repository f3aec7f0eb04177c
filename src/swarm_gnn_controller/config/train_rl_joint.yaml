# gnn_joint: PPO plus behaviour cloning, annealed (thesis Chapter 5's joint objective).
#   ros2 run swarm_gnn_controller train_rl --config train_rl_joint.yaml --out gnn_joint.pt
# Every key is a field of swarm_gnn_controller.training.train_rl.RLConfig; flags override this file.
init: gnn_noise
objective: joint        # -L_PPO + w (bc_demo L_demo + bc_expert L_expert), w annealed
seed: 0
device: auto
threads: 1
scenario: deployment
noise_sigma: 0.7
n_envs: 16
episodes: 1600
pretrain_episodes: 160
pretrain_lr: 1.0e-3
pretrain_epochs: 10
clip: 0.2
gamma: 0.95
gae_lambda: 0.95
# The behaviour-cloning terms anchor the policy, so it can take larger steps than plain PPO.
actor_lr: 3.0e-5
critic_lr: 1.0e-4
log_std_init: -2.0      # exploration std 0.135 m/s
epochs: 4
minibatch: 1024
max_grad_norm: 0.5
entropy_coef: 0.0
frozen: [goal]
critic_hidden: [128, 128]
value_scale: 10.0
# Behaviour cloning: Boids demonstrations (single-step Eq. 3.1 / 3.2 with input noise 0.1, as
# gnn_noise was trained) and the Boids expert's setpoint for the true visited states.
bc_demo: 1.0
bc_expert: 1.0
bc_weight_start: 1.0
bc_weight_end: 0.2
bc_schedule: linear
demos: ''               # empty: generate demo_trajectories x demo_steps with demo_seed
demo_trajectories: 2048 # seed 1, 35 steps: the very set gnn_noise was trained on
demo_steps: 35
demo_seed: 1
demo_noise_sigma: 0.1
demo_batch: 256
expert: default         # Boids preset
eval_episodes: 32
