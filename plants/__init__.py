"""Modelica-style plant models and their FMU build."""

from plants.build import PLANT_FILES, build_plants, plant_spec

__all__ = ["PLANT_FILES", "build_plants", "plant_spec"]
