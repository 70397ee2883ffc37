# DiT noise-prediction policy from pixels (docs/policies.md "Policies from pixels"): two RGB cameras
# and proprioception, as the paper's robot sees. Record its data with
#   tandem record --cameras scene,wrist --image-size 64 --perturb-position 0.015 --perturb-reclose 0.5 ...
# (perturbed demos: 19 of 20 Mini-Chair episodes with a training profile, against 0-2 of 10 on
# plain demos; docs/results.md)
# The camera encoder follows Diffusion Policy's image recipe (ResNet trunk with GroupNorm,
# spatial-softmax keypoints, random 58 x 58 crops of the 64 x 64 frames in training, the centre
# crop at inference; robomimic crops 76 of 84, the same 0.9) at a quarter of ResNet-18's width.
# 64 px rather than robomimic's 84: the person's reaching arm, the readiness cue, is still ~10 x 2
# pixels of the scene camera (docs/results/vision/signals-64px.png), and a training step costs
# about half (docs/benchmarks.md "Policies from pixels"); width 32 costs 2.8x width 16.
name: dit-vision
policy:
  model: {type: dit, hidden: 64, heads: 4, encoder_layers: 1, decoder_layers: 3, mlp_ratio: 4,
          vision: {width: 16, blocks: [2, 2, 2, 2], keypoints: 32, features: 64,
                   crop_height: 58, crop_width: 58}}
  obs_horizon: 2
  t_pred: 16
  policy_rate_hz: 10
  # observation: RGB + proprioception. The end effector's orientation is a quaternion (the
  # simulated arm keeps its orientation, so no sign flips occur; an arm that turns through 180
  # degrees should read a 6-D rotation instead); nothing else from the simulator.
  state_keys: [eef_pos, eef_quat, gripper]
  image_keys: [scene_image, wrist_image]
  action_mask: delta_position
  state_normalization: zscore
  action_normalization: quantile
  # eta 1: stochastic DDIM; measured 8 of 10 Mini-Chair episodes vs 4 of 10 with eta 0 (docs/results.md)
  diffusion: {train_steps: 100, inference_steps: 10, eta: 1.0, clip_sample: true}
  serve_keys: {observation/state: state, observation/image: scene_image,
               observation/wrist_image: wrist_image}
train:
  steps: 10000
  batch_size: 64
  lr: 3.0e-4
  weight_decay: 1.0e-6
  lr_schedule: cosine
  warmup_steps: 500
  final_lr: 1.0e-5
  ema: power
  ema_power: 0.75
  grad_clip: 1.0
  seed: 42
  threads: 1
  log_every: 100
  valid_every: 1000
  checkpoint_every: 1000
