# A small SGDN that trains on a laptop CPU in minutes (the demo's configuration): a ResNet-18
# DeepLabv3+ extractor at 64x64 input with narrow heads and k = 36 angle classes. Same
# architecture as the paper (ASPP, 48-channel stride-4 projection, three two-conv heads),
# smaller widths. Use it on synthetic scenes or as a smoke test on real data.
name: cpu_small
model:
  backbone: resnet18
  num_angle_bins: 36
  input_size: 64
  output_stride: 16
  aspp_rates: [6, 12, 18]
  aspp_channels: 64
  low_level_channels: 16
  head_channels: 32
  pretrained: null
loss:
  confidence_weight: 1.0
  angle_weight: 1.0
  width_weight: 1.0
  positive_weight: 4.0  # grasp pixels are ~1-5 % of a scene: weight them so confidence passes 0.5 early
train:
  epochs: 20
  batch_size: 8
  lr: 1.0e-3
  lr_milestones: [12, 16]
  lr_gamma: 0.5
  val_every: 2
  num_workers: 0
  device: cpu
  amp: "off"
data:
  split: image-wise
  test_fraction: 0.25
  augment:
    crop_size: 64
    rotate: true
    zoom_range: [0.9, 1.1]
    center: label
detect:
  crop: center
