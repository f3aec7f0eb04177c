# gnn_ppo: PPO fine-tuning of gnn_noise under perception noise, the thesis's Chapter 4.3.1 run.
#   ros2 run swarm_gnn_controller train_rl --config train_rl_ppo.yaml --out gnn_ppo.pt
# Every key is a field of swarm_gnn_controller.training.train_rl.RLConfig; flags override this file.
init: gnn_noise         # imitation checkpoint to start from (shipped name or path)
objective: ppo          # Eq. 4.3 alone
seed: 0
device: auto            # auto | cpu | cuda
threads: 1              # torch CPU threads
# Environment: deployment scenario, 5 drones, PyBullet, episodes end at the first contact.
scenario: deployment
noise_sigma: 0.7        # training perception noise of every relay [m, m/s] (thesis code)
n_envs: 16              # episodes per rollout batch, one update per batch
episodes: 1600          # training episodes (the budget)
# Value function first, policy frozen (thesis): Monte-Carlo returns.
pretrain_episodes: 160
pretrain_lr: 1.0e-3
pretrain_epochs: 10
# PPO: facts of the thesis's code.
clip: 0.2
gamma: 0.95
gae_lambda: 0.95
actor_lr: 1.0e-6
critic_lr: 1.0e-5
log_std_init: -5.0      # exploration std exp(-5) = 0.0067 m/s around the GNN's setpoint
epochs: 4
minibatch: 1024
max_grad_norm: 0.5
entropy_coef: 0.0
frozen: [goal]          # goal -> boid message function locked; obstacle and boid ones free
critic_hidden: [128, 128]
value_scale: 10.0
eval_episodes: 32       # deterministic episodes before and after (relay seeds 500000 + i)
