"""The names of the stop rules (``cosim.experiments.stopping``), in a module without numpy:
the command line's parser lists them."""

#: The rules a run may stop on (``--stop-on``), in the order they are tested.
STOP_ON = ("violation", "divergence")
#: What a run stopped by each rule records as ``stopped``.
STOP_REASONS = {"violation": "violation", "divergence": "diverged"}
