# pi0-style flow-matching policy sized for a 2-core CPU (SPEC §7). `tandem train --set a.b=c`
# overrides any field; the resolved config is saved with every checkpoint.
name: flow-small
policy:
  model: {type: flow, hidden: 64, heads: 4, encoder_layers: 1, decoder_layers: 3, mlp_ratio: 4}
  obs_horizon: 2
  t_pred: 16
  policy_rate_hz: 10
  # observation: privileged state, i.e. the robot, the exact positions of the person's hands and of
  # every task object (no real robot knows these); "*" patterns resolve against the dataset.
  # configs/flow-vision.yaml sees what the paper's robot sees instead.
  state_keys: [eef_pos, gripper, hand_left_pos, hand_right_pos, "*_pos"]
  image_keys: []
  action_mask: delta_position
  state_normalization: zscore
  action_normalization: quantile
  flow: {steps: 10, beta_a: 1.5, beta_b: 1.0}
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
