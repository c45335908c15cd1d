"""The flight quality gates of the `perceive.quality` section."""

from __future__ import annotations

from adapters.params import QualityParams
from pasture.perception.quality import QualityGates


def build_quality_gates(section: QualityParams) -> QualityGates:
    return QualityGates(**section.model_dump())
