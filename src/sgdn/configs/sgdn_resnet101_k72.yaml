# The paper's run with k = 72 angle classes (SGDN, sections IV and V-C): DeepLabv3+ on an
# ImageNet ResNet-101 at output stride 16, 320x320 RGB input, Adam, batch 12, 1500 epochs,
# learning rate halved at epochs 200, 500, 800 and 1000. The initial learning rate (1e-4) is
# not in the paper; see sgdn.config.TrainConfig.lr. Pass the data with --data FORMAT:PATH.
name: sgdn_resnet101_k72
model:
  backbone: resnet101
  num_angle_bins: 72
  input_size: 320
  output_stride: 16
  aspp_rates: [6, 12, 18]
  pretrained: imagenet
loss:
  confidence_weight: 1.0
  angle_weight: 1.0
  width_weight: 1.0
  angle_pixels: grasp
  width_pixels: grasp
train:
  epochs: 1500
  batch_size: 12
  lr: 1.0e-4
  lr_milestones: [200, 500, 800, 1000]
  lr_gamma: 0.5
  val_every: 10
  num_workers: 8
  amp: auto
  channels_last: true
data:
  split: image-wise
  test_fraction: 0.25
  augment:
    crop_size: 320
    rotate: true
    center: label
