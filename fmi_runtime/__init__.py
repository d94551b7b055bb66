"""Shared FMI 2.0 runtime of the project's FMUs.

``fmi_runtime/c`` holds the C layer (``fmi2Functions.c`` and the model interface
``model.h``); :mod:`fmi_runtime.description` turns a Python variable list into
``modelDescription.xml``, ``config.h`` and ``variables.c``; :mod:`fmi_runtime.build`
assembles, compiles and zips source FMUs.
"""

from fmi_runtime.description import ModelSpec, Variable

__all__ = ["ModelSpec", "Variable"]
