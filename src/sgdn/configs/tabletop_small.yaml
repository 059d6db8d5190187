# Real tabletop photos on a CPU: SGDN with the ImageNet EfficientNet-Lite0 backbone (offline
# weights, fine-tuned), the whole network started from the shipped grasp model tabletop-small
# (made in two steps, its card says how: this recipe from ImageNet alone, then fine-tuned on
# every real photo with objects zoomed from half to twice their size), 160 px
# object-centred crops, images brought to a 640 px longer side so Cornell (640 x 480) and
# Jacquard (1024 x 1024) objects look alike (then 0.55 of that: a 290 px window), strong
# photometric and geometric augmentation, and training images decoded once into a cache at
# the training scale. Trains in minutes on 2 cores; the recipe and its measured accuracy:
# README "Real photos".
#   sgdn train --config configs/tabletop_small.yaml --data cornell:PATH train.max_minutes=10
name: tabletop_small
model:
  backbone: efficientnet_lite0
  pretrained: efficientnet-lite0
  init_weights: tabletop-small  # start from the shipped grasp model (README); null: ImageNet alone
  frozen_stages: 4  # the stem and the first three stages keep ImageNet's weights and statistics (README)
  num_angle_bins: 36
  input_size: 160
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
  epochs: 30
  batch_size: 4
  lr: 1.0e-3
  lr_milestones: [20, 26]
  lr_gamma: 0.3
  val_every: 5
  num_workers: 2
  num_threads: 1  # a shared 2-core CPU: one torch thread per process is several times faster
  device: cpu
  amp: "off"
data:
  split: none  # every image trains (little data); measure with --split object-wise
  test_fraction: 0.25
  region_sparse_opening_fraction: 0.3  # images with a few hand-labelled rectangles (README)
  cache_dir: ~/.cache/sgdn/resized
  augment:
    crop_size: 160
    long_side: 640
    scale: 0.55
    rotate: true
    zoom_range: [0.5, 2.0]  # objects from half to twice their size (docs/experiments.md)
    center: label
    translate_px: 40
    color_jitter: 0.3
    blur: 1.0
    noise: 6.0
detect:
  confidence_threshold: 0.05  # report the best pixel unless it is clearly not a grasp
  sigma: 3.0  # pick the best neighbourhood, not the best pixel (README "Real photos")
  min_opening_px: 20  # network-input pixels: 36 px of a Cornell photo (README "Real photos")
  point_score: grasp-x-direction  # points ranked by grasp x direction probability (README)
  crop: object  # centred on what the image shows
