# Real tabletop photos on a CPU: SGDN with the ImageNet EfficientNet-Lite0 backbone (offline
# weights), 224 px object-centred crops, images brought to a 640 px longer side so Cornell
# (640 x 480) and Jacquard (1024 x 1024) objects look alike, strong photometric and geometric
# augmentation, decoded images cached at the training scale. Trains in minutes on 2 cores;
# the recipe and its measured accuracy: README "Real photos".
name: tabletop_small
model:
  backbone: efficientnet_lite0
  pretrained: efficientnet-lite0
  num_angle_bins: 36
  input_size: 224
  output_stride: 16
  aspp_rates: [6, 12, 18]
  aspp_channels: 96
  low_level_channels: 24
  head_channels: 48
loss:
  confidence_weight: 1.0
  angle_weight: 1.0
  width_weight: 1.0
  positive_weight: 4.0
train:
  epochs: 60
  batch_size: 8
  lr: 5.0e-4
  lr_milestones: [40, 52]
  lr_gamma: 0.3
  val_every: 5
  num_workers: 2
  device: cpu
  amp: "off"
data:
  split: image-wise
  test_fraction: 0.25
  eval_crop: object
  cache_dir: ~/.cache/sgdn/resized
  augment:
    crop_size: 224
    long_side: 640
    scale: 0.75
    rotate: true
    zoom_range: [0.8, 1.25]
    center: label
    translate_px: 40
    color_jitter: 0.3
    blur: 1.0
    noise: 6.0
