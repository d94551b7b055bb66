"""Modelica-style plant models and their FMU build."""

from plants.build import (
    GENERATED_DIR,
    PLANT_FILES,
    build_plants,
    plant_spec,
    plant_spec_fmi3,
    start_parameter,
)

__all__ = [
    "GENERATED_DIR",
    "PLANT_FILES",
    "build_plants",
    "plant_spec",
    "plant_spec_fmi3",
    "start_parameter",
]
