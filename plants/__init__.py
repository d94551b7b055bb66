"""Modelica-style plant models and their FMU build."""
