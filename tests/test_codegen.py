"""The committed kernels are exactly what codegen makes from symbolic.py."""

from __future__ import annotations

from fmu_controller import codegen


def test_generated_kernels_are_up_to_date():
    for path, text in codegen.generate().items():
        assert path.read_text() == text, (
            f"{path} is out of date: run python -m fmu_controller.codegen"
        )
