# PPO hyperparameters per env id, in rl-zoo3's format (usable with
# `python -m rl_zoo3.train --algo ppo --env tripod_gym/Walk-v0 --gym-packages tripod_gym
#  --conf-file <this file>`) and read by `python -m tripod_gym train --algo ppo`.
# n_timesteps is the default budget; `train --timesteps` overrides it. Chosen for 2 CPU
# cores: 16 envs x 128 steps per rollout (2048 transitions), small nets.
tripod_gym/Stand-v0:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

tripod_gym/Walk-v0:
  n_envs: 16
  # 1.2M: at velocity weight 4 the 1.2M checkpoints of seeds 0, 1 and 2 already met every
  # walk aim (speed error over 1 s windows 0.012-0.018 m/s on four held-out seed sets, no
  # falls on rapier, under randomisation or on the simple preset), in 60% of 2M's training
  # time (416-461 s); 1M missed (0.021 m/s on seed 0). 2M went on to 0.012-0.015 m/s, but
  # seeds 2 and 3 then fell on the simple preset (README "1.2M steps, velocity tracking
  # weighted 5"). At velocity weight 2, 2M had beaten 1.5M.
  n_timesteps: !!float 1.2e6
  # Mirror-symmetric by construction (tripod_gym.symmetry.MirrorPolicy; tripod_gym's train
  # resolves the name): a plain MLP learned to turn one way only.
  policy: 'MirrorMlpPolicy'
  # The critic also sees the filtered velocity the reward scores, the velocity and the
  # height (tripod_gym.critic; the actor and the policy file do not).
  vec_env_wrapper: tripod_gym.critic.CriticObs
  # Trained as deployed: the robot runtime holds the servos' goals to 4x their no-load speed
  # (4 rad/s; tripod-driver's TARGET_RATE_PER_NO_LOAD_SPEED), and a goal reaches the servos
  # about 4 ms after the observation it answers (the bus work of a cycle, README "Deploy"),
  # i.e. 2 physics steps of latency. Domain randomisation on (masses, friction, restitution,
  # motor strength, latency 0-3 physics steps, sensor noise, pushes every ~4 s):
  # [randomization]; one episode in eight on the rapier backend (sim-to-sim randomisation:
  # rapier scored 13-20% below reduced for policies trained on reduced alone, 7-12% with it;
  # it costs 10-20% more training time). (Ending episodes on the runtime's tracking-error stop,
  # task_max_tracking_error_rad=0.6, was measured worse: 5 of 16 episodes stopped.)
  # Walk's reward, reweighted for training (README "Learned gaits", "A level body"): the
  # platform's tilt costs 10x the default (task_weights_upright 10). With the default the
  # std 0.22 policies learned a rocking walk (mean tilt 0.19-0.25 rad, the scripted gaits
  # 0.03-0.05) that scored as well as a level one and tipped over under pushes (seed 0: 5
  # falls in 48 randomised episodes). Level (0.05 rad), seed 0's speed error over 1 s windows
  # rose from 0.013 to 0.023 m/s; velocity tracking weighted 3, not 2
  # (task_weights_lin_vel_tracking), brought it to 0.019, weighted 4 to 0.012-0.015 over 2M
  # steps (seeds 0, 1, 2), at a tilt of 0.13-0.15 rad on seeds 0 and 2 (README "Velocity
  # tracking weighted 4"). Over 1.2M steps, weight 4 left seed 3 at 0.022 m/s; weighted 5
  # seeds 0, 2 and 3 track to 0.013-0.017 and walk level again (0.04-0.06 rad), with
  # yaw-rate errors of 0.026-0.044 rad/s (README "1.2M steps, velocity tracking weighted 5").
  env_kwargs: "dict(motor_max_target_rate_rad_per_s=16.0, motor_latency_steps=2, randomization_enabled=True, randomization_rapier_episode_share=0.125, task_weights_upright=10.0, task_weights_lin_vel_tracking=5.0)"
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  # log_std_init -1.5 (noise std 0.22): with more noise the deterministic policy, whose mean
  # PPO learns under the noise, stumbles early in training (std 0.37, seed 0: 4 falls in 16
  # at 200k steps) and the learning curve fell below its start: 34-47% with std 0.61 (-0.5),
  # 5-38% with std 0.37 (-1.0), 9.6% with std 0.29. With 0.22 it stayed above its start on
  # seeds 0, 1 and 2 over 400k steps and over the 2M of seeds 0 and 2. With the default
  # reward weights seed 0's policy then rocked and fell under pushes (env_kwargs above)
  # (README "Learned gaits", "Less initial noise"). At the weights above, three training
  # seeds of six dip 5.4-15.4% below their start at 100k-300k (in two, the noise slows the
  # walk and the noise-free mean overshoots the command). Std 0.17 (-1.75) left one seed of
  # six dipping (3.5%) but its policies scored 11-21% below reduced on MuJoCo, against 2-5%
  # at 0.22: not kept (README "Initial noise std 0.17, measured and not kept").
  # gSDE (use_sde: True, sde_sample_freq: 4, log_std_init -3.5, target_kl: 0.02) was measured
  # and not kept: seed 0's curve no longer dipped (-2.7%) but its speed error rose to 0.022
  # m/s, and seed 2's curve still fell 10% (README "Learned gaits").
  # A smaller critic (vf=[128, 128]) cut PPO's update step by 29% but was measured and not
  # kept: seed 0's speed error rose to 0.024 m/s, its curve fell 6% at 400k and it fell in 9
  # of 16 episodes on the simple mass preset (README "A cheaper forward pass").
  policy_kwargs: "dict(log_std_init=-1.5, net_arch=dict(pi=[256, 256], vf=[256, 256]))"

tripod_gym/LiftLeg-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  # Mirror-symmetric (lifting leg b mirrors lifting leg c), as Walk.
  policy: 'MirrorMlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
