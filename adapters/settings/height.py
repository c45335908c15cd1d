"""The height relation of the `height` section."""

from __future__ import annotations

from adapters.params import HeightParams
from pasture.history.height import HeightRelation
from pasture.registry import get_height_relation


def build_height_relation(section: HeightParams) -> HeightRelation:
    """The chosen relation with its coefficients."""
    coefficients = getattr(section, section.relation).model_dump()
    return get_height_relation(section.relation)(**coefficients)
