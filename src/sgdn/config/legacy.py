"""Keys of earlier sgdn releases and how old config dicts are brought up to date."""

from __future__ import annotations

from sgdn.config._checks import _check

LEGACY_KEYS: dict[str, str | None] = {
    # the detect section gathered the inference settings (2026-12)
    "train.confidence_threshold": "detect.confidence_threshold",
    "train.confidence_sigma": "detect.sigma",
    "train.min_opening_px": "detect.min_opening_px",
    "train.point_score": "detect.point_score",
    "data.eval_crop": "detect.crop",
    # removed: measured and not adopted (docs/experiments.md)
    "train.budget_schedule": None,
    "data.region_sparse_unknown_fraction": None,
}
"""Keys of earlier sgdn releases: ``"section.field"`` -> its new ``"section.field"`` (moved), or
None (removed: docs/experiments.md says what it was and why it left). Checkpoints and shipped
models written before a change keep loading: :func:`upgrade_config_dict` moves their values and
drops removed keys. The one home of every rename."""


def upgrade_config_dict(data: dict, strict: bool = False) -> dict:
    """``data`` (a plain config dict) with :data:`LEGACY_KEYS` applied: a moved key's value goes
    to its new place (unless that is set too), a removed key is dropped. ``strict`` (a config
    file a user edits): a removed key is refused, naming docs/experiments.md, instead."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in (data or {}).items()}
    for old, new in LEGACY_KEYS.items():
        section, _, name = old.partition(".")
        node = data.get(section)
        if not isinstance(node, dict) or name not in node:
            continue
        value = node.pop(name)
        if new is None:
            _check(
                not strict,
                f"{old} was removed from sgdn (docs/experiments.md says why); delete it",
            )
            continue
        new_section, _, new_name = new.partition(".")
        target = data.setdefault(new_section, {})
        if isinstance(target, dict):
            target.setdefault(new_name, value)
    return data
