"""Typed experiment configuration: one dataclass per concern, YAML files that mirror them.

An experiment file (``configs/*.yaml``) has the sections ``model``, ``loss``, ``train``,
``data`` and ``detect`` whose keys are the fields of :class:`ModelConfig`, :class:`LossConfig`,
:class:`TrainConfig`, :class:`DataConfig` (with ``data.augment``: :class:`AugmentConfig`) and
:class:`DetectConfig`; missing keys take the defaults (the paper's choices where the paper
gives one). Command-line overrides are ``section.field=value`` strings (``train.epochs=3``,
``model.aspp_rates=[6,12,18]``), values parsed as YAML.

Checkpoints carry :func:`config_to_dict` of the experiment, so a model is always rebuilt from
the exact configuration it was trained with (:func:`config_from_dict`); keys of earlier
releases are moved or dropped by :func:`upgrade_config_dict` (:data:`LEGACY_KEYS`).

Modules: :mod:`~sgdn.config.sections` (model, loss, train, data, the experiment),
:mod:`~sgdn.config.detect` (the detect section), :mod:`~sgdn.config.files` (dicts, YAML,
overrides), :mod:`~sgdn.config.legacy` (old keys).
"""

from sgdn.config.detect import (
    CROPS,
    DETECT_FIELDS,
    DTYPES,
    OPENINGS,
    POINT_SCORES,
    TTA_MODES,
    DetectConfig,
    override_detect,
)
from sgdn.config.files import (
    apply_overrides,
    config_from_dict,
    config_to_dict,
    dump_config,
    load_config,
    packaged_config,
)
from sgdn.config.legacy import LEGACY_KEYS, upgrade_config_dict
from sgdn.config.sections import (
    AugmentConfig,
    DataConfig,
    ExperimentConfig,
    LossConfig,
    ModelConfig,
    TrainConfig,
)

__all__ = [
    "CROPS",
    "DETECT_FIELDS",
    "DTYPES",
    "LEGACY_KEYS",
    "OPENINGS",
    "POINT_SCORES",
    "TTA_MODES",
    "AugmentConfig",
    "DataConfig",
    "DetectConfig",
    "ExperimentConfig",
    "LossConfig",
    "ModelConfig",
    "TrainConfig",
    "apply_overrides",
    "config_from_dict",
    "config_to_dict",
    "dump_config",
    "load_config",
    "override_detect",
    "packaged_config",
    "upgrade_config_dict",
]
