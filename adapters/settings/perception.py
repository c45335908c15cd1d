"""How the `perceive` section perceives a flight: its method (ground fit, crop, quality gates)
and its per-cell statistics."""

from __future__ import annotations

from adapters.params import PerceiveParams
from pasture.perception.flight import PerceptionMethod, statistic_name
from pasture.perception.processing import ClothSettings
from pasture.perception.quality import QualityGates


def build_perception(section: PerceiveParams) -> PerceptionMethod:
    return PerceptionMethod(section.fit, ClothSettings(**section.cloth.model_dump()),
                            section.crop_margin_m, section.ground_sigmas, section.bare_sigmas,
                            QualityGates(**section.quality.model_dump()))


def build_statistics(section: PerceiveParams) -> dict[str, str | float]:
    """The per-cell statistics by name (`perceive.statistics`), in their order."""
    return {statistic_name(s): s if isinstance(s, str) else float(s) for s in section.statistics}
