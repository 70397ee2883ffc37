# The paper's LBM-style DiT size (hidden 768, 8 blocks) with its Table 3a optimisation settings:
# AdamW, lr 2e-5 constant, weight decay 1e-6, betas (0.9, 0.999), 100k steps, batch 80 x 4
# accumulation, EMA power 0.75, seed 42. Meant for a GPU build of tandem; far too slow here.
name: dit-paper
policy:
  model: {type: dit, hidden: 768, heads: 12, encoder_layers: 4, decoder_layers: 8, mlp_ratio: 4}
  obs_horizon: 2
  t_pred: 16
  policy_rate_hz: 10
  state_keys: [eef_pos, gripper, hand_left_pos, hand_right_pos, "*_pos"]
  image_keys: []
  action_mask: delta_position
  state_normalization: zscore
  action_normalization: quantile
  diffusion: {train_steps: 100, inference_steps: 10, eta: 0.0, clip_sample: true}
  serve_keys: {observation/state: state}
train:
  steps: 100000
  batch_size: 80
  grad_accumulation: 4
  lr: 2.0e-5
  weight_decay: 1.0e-6
  beta1: 0.9
  beta2: 0.999
  lr_schedule: constant
  ema: power
  ema_power: 0.75
  grad_clip: 1.0
  seed: 42
  threads: 1
  log_every: 100
  valid_every: 5000
  checkpoint_every: 5000
