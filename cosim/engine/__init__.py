"""The generic co-simulation engine: FMI 2 CS participants, the fixed-step master, result files."""

#: The co-simulation engines: the fmpy master (the reference) and the native batch master.
#: Here, not in a module that imports fmpy or numpy: the command line's parser lists them.
ENGINES = ("fmpy", "native")
