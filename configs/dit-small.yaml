# DiT noise-prediction policy sized for a 2-core CPU (SPEC §7). `tandem train --set a.b=c`
# overrides any field; the resolved config is saved with every checkpoint.
name: dit-small
policy:
  model: {type: dit, hidden: 64, heads: 4, encoder_layers: 1, decoder_layers: 3, mlp_ratio: 4}
  obs_horizon: 2
  t_pred: 16
  policy_rate_hz: 10
  # observation: privileged state, i.e. the robot, the exact positions of the person's hands and of
  # every task object (no real robot knows these); "*" patterns resolve against the dataset.
  # configs/dit-vision.yaml sees what the paper's robot sees instead.
  state_keys: [eef_pos, gripper, hand_left_pos, hand_right_pos, "*_pos"]
  image_keys: []
  action_mask: delta_position
  state_normalization: zscore
  action_normalization: quantile
  # eta 1: stochastic DDIM; measured 8 of 10 Mini-Chair episodes vs 4 of 10 with eta 0 (docs/results.md)
  diffusion: {train_steps: 100, inference_steps: 10, eta: 1.0, clip_sample: true}
  serve_keys: {observation/state: state}
train:
  steps: 6000
  batch_size: 64
  lr: 1.0e-3
  weight_decay: 1.0e-6
  lr_schedule: cosine
  warmup_steps: 200
  final_lr: 1.0e-5
  ema: power
  ema_power: 0.75
  grad_clip: 1.0
  seed: 42
  threads: 1
  log_every: 100
  valid_every: 1000
  checkpoint_every: 1000
