"""Where the controller settings are spelled (the files that name each one), and the
study entry points.

A setting (``fmu_controller.settings``) is defined once; everything else is derived from
the record. This module finds the hand-written source files (``.py``, ``.c``, ``.h``
outside ``tests/`` and generated code) that still spell a setting's name as a word, so
that ``cosim architecture`` can print them and ``tests/test_architecture.py`` can hold
the option settings to their homes (:data:`HOMES`: the record, the math, the C kernel).
"""

from __future__ import annotations

import re
from pathlib import Path

from cosim.architecture import CLIENTS, PACKAGES, ROOT
from fmu_controller.settings import OPTIONS, SETTINGS

#: Suffixes of the source files searched.
SOURCE_SUFFIXES = (".py", ".c", ".h")
#: The first line of a generated file contains this (``cosim codegen``'s banner).
GENERATED_MARK = "do not edit"
#: Where a setting may be spelled: the record, the math that uses it, the C kernel (a
#: trailing ``/`` covers a folder). docs/architecture.md, "Add a controller setting".
HOMES = (
    "fmu_controller/settings.py",
    "fmu_controller/controllers.py",
    "fmu_controller/component.py",
    "fmu_controller/fmu/",
)
#: The settings held to HOMES: the options a study variant names.
GUARDED = tuple(s.name for s in OPTIONS)


def hand_written_sources(root: Path | str = ROOT) -> list[Path]:
    """Every hand-written source file of the packages and the client folders but ``tests``
    (paths relative to ``root``): not under a ``generated`` folder, no generated banner."""
    root = Path(root)
    folders = [*PACKAGES, *(c.folder for c in CLIENTS if c.folder != "tests")]
    out = []
    for folder in folders:
        for path in sorted((root / folder).rglob("*")):
            if path.suffix not in SOURCE_SUFFIXES or "generated" in path.parts:
                continue
            with path.open(encoding="utf-8") as f:
                if GENERATED_MARK in f.readline().lower():
                    continue
            out.append(path.relative_to(root))
    return out


def pattern(name: str) -> re.Pattern[str]:
    """How a setting's name is spelled in code: a snake-case name (``some_mode``) as a
    word anywhere; a plain English word (``gain``) only in code forms (a keyword or an
    assignment ``gain =``, a string ``"gain"``, an attribute ``.gain``, an option
    ``--gain``), not in prose such as "the loop gain"."""
    n = re.escape(name)
    if "_" in name:
        return re.compile(rf"\b{n}\b")
    return re.compile(rf"\b{n}\s*=(?!=)|[\"']{n}[\"']|\.{n}\b|--{n}\b")


def spellings(root: Path | str = ROOT) -> dict[str, list[str]]:
    """``{setting: [files spelling its name]}`` (``pattern``) for every controller setting."""
    texts = {
        p.as_posix(): (Path(root) / p).read_text(encoding="utf-8")
        for p in hand_written_sources(root)
    }
    return {
        s.name: [f for f, text in texts.items() if pattern(s.name).search(text)] for s in SETTINGS
    }


def at_home(file: str) -> bool:
    """True if ``file`` is one of :data:`HOMES` (or inside a home folder)."""
    return any(file == h or (h.endswith("/") and file.startswith(h)) for h in HOMES)


def entry_points() -> list[str]:
    """The lines of ``cosim architecture`` on the studies: each command, its plan and the
    function making its runs (``cosim.experiments.plans.ENTRY_POINTS``)."""
    from cosim.experiments.plans import ENTRY_POINTS

    lines = ["study entry points (each through cosim.experiments.pipeline.execute):"]
    return lines + [f"  {cmd}: plan {name!r} from {where}" for cmd, name, where in ENTRY_POINTS]


def report(root: Path | str = ROOT, shown: int = 8) -> list[str]:
    """The lines of ``cosim architecture`` on the settings: per setting, how many files
    spell it and (up to ``shown``) which; the guarded ones outside their homes marked."""
    lines = ["settings spelled in hand-written source files (tests and generated code aside):"]
    for name, files in spellings(root).items():
        listed = ", ".join(files[:shown]) + (
            f", ... ({len(files) - shown} more)" if len(files) > shown else ""
        )
        lines.append(f"  {name}: {len(files)} file(s): {listed}")
        if name in GUARDED:
            lines += [f"    outside its homes: {f}" for f in files if not at_home(f)]
    return lines
