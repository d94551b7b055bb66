"""The project's names, defined once: state, inputs, modes, variants, examples, default Ts.

Every other module, the generated C headers and the FMUs' variable lists take these
names from here (docs/architecture.md, "one vocabulary").
"""

from __future__ import annotations

#: The plant state, eqs. (WMR-1), (WMR-2): the plant's outputs and the controller's inputs.
STATE_NAMES = ("x", "y", "theta", "v", "omega")
#: The accelerations (u1, u2) = (v', omega'): the controller's outputs, the plant's inputs.
CONTROL_NAMES = ("u1", "u2")
#: Controller modes; the index is the value of the FMU parameter ``mode``.
MODES = ("nominal", "pmn", "qp")
MODE_INDEX = {name: i for i, name in enumerate(MODES)}
#: The paper's examples, shipped as ``cosim/scenarios/<name>.toml``.
EXAMPLES = ("example1", "example2")
#: Study variants: a mode, with the QP's sampled-data margin and/or delay predictor, and
#: the deadlock remedy (``+detour``, docs/theory.md section 7); the settings each names
#: are ``fmu_controller.settings.variant_settings``.
VARIANTS = (*MODES, "qp+margin", "qp+predict", "qp+margin+predict", "qp+detour")
#: Default sample period Ts (s) of the component, the FMU and a scenario.
DEFAULT_TS = 1e-3

