"""The sections of an experiment: the network, its loss, its training and its data
(:class:`ExperimentConfig`; how it detects: :class:`sgdn.config.detect.DetectConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from sgdn.config._checks import _check, _finite
from sgdn.config.detect import DetectConfig

MAX_LR = 10.0
"""The largest ``train.lr`` accepted: past it Adam's and SGD's updates overflow float32."""


@dataclass
class ModelConfig:
    """The SGDN network (paper section IV); defaults are the paper's model."""

    backbone: str = "resnet101"  # ImageNet ResNet-101 in the paper; see sgdn.model.BACKBONES
    num_angle_bins: int = 120  # k: 36, 72 or 120 in the paper
    input_size: int = 320  # square network input in pixels; a multiple of 16
    output_stride: int = 16  # backbone stride at the ASPP (16 in the paper; 8 also works)
    aspp_rates: tuple[int, ...] = (6, 12, 18)  # atrous rates at output stride 16
    aspp_channels: int = 256  # DeepLabv3+ ASPP width
    low_level_channels: int = 48  # DeepLabv3+ projection of the stride-4 features
    head_channels: int = 256  # hidden width of each head's first 3x3 conv (not in the paper)
    # "imagenet": torchvision's weights (ResNets, MobileNetV3; download, cached);
    # "efficientnet-lite0": the installed package's weights (backbone efficientnet_lite0; offline)
    pretrained: str | None = None
    backbone_weights: str | None = None  # local state-dict file for the backbone (offline)
    # a checkpoint (sgdn train / demo) of the same network whose weights start this run, e.g.
    # synthetic pretraining, then real fine-tuning; they replace pretrained / backbone_weights.
    # Or a shipped model's name (sgdn.pretrained: "tabletop-small") to fine-tune it
    init_weights: str | None = None
    # Backbone stages that keep their (pretrained) weights and batch-norm statistics, from the
    # input: 0 trains everything, 1 freezes the stem, n the stem and n - 1 stages after it
    frozen_stages: int = 0


@dataclass
class LossConfig:
    """The three loss terms (paper section IV-B) and which pixels each covers.

    The paper's reading: confidence is a 2-class softmax cross-entropy over every pixel (grasp
    vs not); angle is a sigmoid (multi-label) cross-entropy and width a mean squared error on
    the encoded width, both only where a grasp is labelled (their targets are undefined
    elsewhere). Each term is a mean over the pixels (and for angle, classes) it covers; the
    total is the weighted sum. Beyond the paper, ``direction_weight`` adds a term that asks
    which of two opposite angle classes a one-way grasp is (:mod:`sgdn.model.losses`).
    """

    confidence_weight: float = 1.0
    angle_weight: float = 1.0
    width_weight: float = 1.0
    angle_pixels: str = "grasp"  # "grasp": labelled pixels only; "all": every pixel (target 0)
    width_pixels: str = "grasp"  # "grasp" or "all" (width target 0 off-grasp)
    positive_weight: float = 1.0  # class weight of "graspable" in the confidence term
    # weight of the direction term: where a label tells theta from theta + pi (a one-way grasp
    # pixel), a 2-class cross-entropy between the two opposite angle classes (0: the paper)
    direction_weight: float = 0.0

    def __post_init__(self) -> None:
        for name in ("angle_pixels", "width_pixels"):
            if getattr(self, name) not in ("grasp", "all"):
                raise ValueError(
                    f"loss.{name} must be 'grasp' or 'all', got {getattr(self, name)!r}"
                )
        for name in ("confidence_weight", "angle_weight", "width_weight", "direction_weight"):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, f"loss.{name} must be >= 0, got {value}")
        _check(
            _finite(self.positive_weight) and self.positive_weight > 0,
            f"loss.positive_weight must be > 0, got {self.positive_weight}",
        )


@dataclass
class TrainConfig:
    """Optimisation and run control (paper section V-C for the defaults)."""

    epochs: int = 1500  # paper
    batch_size: int = 12  # paper (per process under torchrun)
    # Initial learning rate: not given in the paper. 1e-4 is the usual Adam rate for
    # fine-tuning an ImageNet DeepLab backbone with freshly initialised heads; with the paper's
    # halvings it ends at 6.25e-6 after epoch 1000.
    lr: float = 1e-4
    lr_milestones: tuple[int, ...] = (200, 500, 800, 1000)  # epochs where lr is multiplied
    lr_gamma: float = 0.5  # paper: halved at each milestone
    weight_decay: float = 0.0
    seed: int = 0
    val_every: int = 10  # epochs between validations (and always after the last epoch)
    # Validate and save an exponential moving average of the weights, updated after every
    # step with this decay (sgdn.train.averaging); 0: the last weights (paper)
    ema_decay: float = 0.0
    num_workers: int = 4  # DataLoader workers per process (0: load in the main process)
    device: str = "auto"  # "auto" (cuda if available), "cpu", "cuda", "cuda:1", ...
    amp: str = "auto"  # "auto" (bf16 on a supporting GPU), "bf16" or "off"; CPU is always off
    channels_last: bool = True  # memory format on GPU only
    # Wall-clock budget: training stops once it is spent (mid-epoch), then validates and saves
    max_minutes: float | None = None
    # torch's intra-op threads per process (None: torch's default, one per core). On a CPU
    # shared with other work, 1 avoids threads waiting on each other (several times faster)
    num_threads: int | None = None
    max_steps_per_epoch: int | None = None  # cap on batches per epoch (smoke runs, benchmarks)
    checkpoint_every: int = 1  # epochs between writes of last.pt

    def __post_init__(self) -> None:
        _check(
            _finite(self.ema_decay) and 0 <= self.ema_decay < 1,
            f"train.ema_decay must be in [0, 1) (0: off), got {self.ema_decay}",
        )
        if self.amp not in ("auto", "bf16", "off"):
            raise ValueError(f"train.amp must be 'auto', 'bf16' or 'off', got {self.amp!r}")
        if self.batch_size < 1 or self.epochs < 1:
            raise ValueError("train.batch_size and train.epochs must be >= 1")
        _check(
            _finite(self.lr) and 0 < self.lr <= MAX_LR,
            f"train.lr must be > 0 and <= {MAX_LR:g}, got {self.lr} (the paper's is 1e-4)",
        )
        _check(
            _finite(self.lr_gamma) and 0 < self.lr_gamma <= 1,
            f"train.lr_gamma must be > 0 and <= 1 (the rate is multiplied by it at each "
            f"milestone; the paper's is 0.5), got {self.lr_gamma}",
        )
        _check(
            _finite(self.weight_decay) and self.weight_decay >= 0,
            f"train.weight_decay must be >= 0, got {self.weight_decay}",
        )
        for name in ("val_every", "checkpoint_every"):
            value = getattr(self, name)
            _check(value >= 1, f"train.{name} must be >= 1 (epochs), got {value}")
        _check(self.num_workers >= 0, f"train.num_workers must be >= 0, got {self.num_workers}")
        threads = self.num_threads
        _check(
            threads is None or threads >= 1,
            f"train.num_threads must be >= 1 (or null: torch's default), got {threads}",
        )
        steps = self.max_steps_per_epoch
        _check(
            steps is None or steps >= 1,
            f"train.max_steps_per_epoch must be >= 1 (or null: no cap), got {steps}",
        )
        minutes = self.max_minutes
        _check(
            minutes is None or (_finite(minutes) and minutes > 0),
            f"train.max_minutes must be > 0 (or null: no budget), got {minutes}",
        )


@dataclass(frozen=True)
class AugmentConfig:
    """Online augmentation for training (paper section V-A); evaluation never augments."""

    crop_size: int = 320  # network input side; the paper crops 320 x 320 from Cornell's 640 x 480
    rotate: bool = True  # random angle in [0, 2*pi): the direction is learnt, so all of them
    zoom_range: tuple[float, float] = (0.9, 1.1)  # random zoom about the crop centre
    hflip: bool = False  # mirrors angles too (theta -> pi - theta); off in the paper
    color_jitter: float = 0.0  # max relative brightness / contrast / saturation change
    center: str = "label"  # "label": mean of grasp pixels (paper); "image": image centre
    translate_px: float = 0.0  # random shift of the crop centre, so grasps are not always central
    scale: float = 1.0  # fixed resize before augmenting (e.g. 0.3125 for 1024 px Jacquard)
    # None: ``scale`` alone. A number: images are first resized so their longer side is this
    # many pixels, so one model sees Cornell (640 x 480) and Jacquard (1024 x 1024) objects at
    # similar pixel sizes; ``scale`` applies after it (sgdn.data.crops.image_scale)
    long_side: int | None = None
    blur: float = 0.0  # max Gaussian blur sigma (network-input pixels), drawn for half the images
    noise: float = 0.0  # max sensor-noise std (grey levels), drawn per image

    def __post_init__(self) -> None:
        if self.crop_size < 1:
            raise ValueError(f"crop_size must be >= 1, got {self.crop_size}")
        lo, hi = self.zoom_range
        if not 0 < lo <= hi:
            raise ValueError(
                f"zoom_range must be (lo, hi) with 0 < lo <= hi, got {self.zoom_range}"
            )
        if self.center not in ("label", "image"):
            raise ValueError(f"center must be 'label' or 'image', got {self.center!r}")
        if self.color_jitter < 0 or self.scale <= 0:
            raise ValueError("color_jitter must be >= 0 and scale > 0")
        _check(self.translate_px >= 0, f"translate_px must be >= 0, got {self.translate_px}")
        _check(
            self.long_side is None or self.long_side >= 16,
            f"long_side must be >= 16 pixels (or null), got {self.long_side}",
        )
        for name in ("blur", "noise"):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, f"{name} must be >= 0, got {value}")


@dataclass
class DataConfig:
    """Which data, which split, and how images become network inputs."""

    spec: str | None = None  # FORMAT:PATH (see sgdn.data.open_dataset); None: passed in code
    split: str = "image-wise"  # "image-wise", "object-wise" or "none" (all train, all validate)
    split_seed: int = 0
    test_fraction: float = 0.25  # paper: 75 % train, 25 % test
    # Cross-validation: objects (object-wise) or images (image-wise) dealt into num_folds folds
    # and fold `fold` held out, instead of test_fraction (sgdn.data.splits); None: no folds
    num_folds: int | None = None
    fold: int = 0
    # Online augmentation (crop centred on the labels, rotation, zoom); its crop_size is the
    # network input side and must equal model.input_size.
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    # Triangle base d in original-image pixels for validation (the rectangle's jaw). None: the
    # dataset's own (synthetic scenes: 40 * image_size / 320) or the paper's 40 px.
    gripper_base_px: float | None = None
    # A file of "<image id> <object id>" lines naming each image's object, for object-wise
    # splits of data that carries no object ids (e.g. Cornell images without z.txt)
    object_ids: str | None = None
    # Extra training scenes (a dataset spec, e.g. synth:400:0:320:tabletop), added to the
    # training split only: validation stays on the held-out part of data.spec
    extra_train: str | None = None
    # How many times each part of data.spec ("A+B+...", in order) appears in an epoch of
    # training, e.g. [2, 1]: a few photos of one's own objects weigh twice beside a larger
    # set; extra_train scenes appear once. None: every training image once
    train_repeats: list[int] | None = None
    # Region labels from parallel-jaw rectangles (sgdn.data.labels.RegionRule): the strip's
    # thickness along the closing direction as a fraction of the opening, and its length as a
    # fraction of the jaw
    region_opening_fraction: float = 0.15
    region_jaw_fraction: float = 1.0
    # Images with fewer than region_sparse_below rectangles (a few hand-labelled examples, as
    # Cornell's 2-8, not an exhaustive set, as Jacquard's 38-186) get strips this fraction of
    # the opening thick instead; None: every image alike
    region_sparse_opening_fraction: float | None = None
    region_sparse_below: int = 20
    # Training images decoded and resized once to the training scale, kept in this folder
    # (keyed by file and scale); None: decode every sample
    cache_dir: str | None = None

    def __post_init__(self) -> None:
        for name in ("region_opening_fraction", "region_jaw_fraction"):
            value = getattr(self, name)
            _check(_finite(value) and 0 < value <= 1, f"data.{name} must be in (0, 1], got {value}")
        repeats = self.train_repeats
        _check(
            repeats is None
            or (len(repeats) > 0 and all(isinstance(r, int) and r >= 1 for r in repeats)),
            f"data.train_repeats must be a list of integers >= 1 (or null), got {repeats}",
        )
        sparse = self.region_sparse_opening_fraction
        _check(
            sparse is None or (_finite(sparse) and 0 < sparse <= 1),
            f"data.region_sparse_opening_fraction must be in (0, 1] or null, got {sparse}",
        )
        _check(
            self.region_sparse_below >= 1,
            f"data.region_sparse_below must be >= 1 rectangles, got {self.region_sparse_below}",
        )
        if self.split not in ("image-wise", "object-wise", "none"):
            raise ValueError(
                f"data.split must be image-wise, object-wise or none, got {self.split!r}"
            )
        _check(
            _finite(self.test_fraction) and 0 < self.test_fraction < 1,
            f"data.test_fraction must be in (0, 1), got {self.test_fraction}",
        )
        folds = self.num_folds
        _check(
            folds is None or (isinstance(folds, int) and folds >= 2),
            f"data.num_folds must be an integer >= 2 (or null: no folds), got {folds}",
        )
        _check(
            folds is None or 0 <= self.fold < folds,
            f"data.fold must be in [0, data.num_folds={folds}), got {self.fold}",
        )
        base = self.gripper_base_px
        _check(
            base is None or (_finite(base) and base > 0),
            f"data.gripper_base_px must be > 0 pixels (or null), got {base}",
        )


@dataclass
class ExperimentConfig:
    """One experiment: the network, its loss, its training, its data and how it detects."""

    name: str = "sgdn"
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    data: DataConfig = field(default_factory=DataConfig)
    detect: DetectConfig = field(default_factory=DetectConfig)
