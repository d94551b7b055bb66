"""The layer order of the project, written down once, and the import graph checked against it.

Every module of the project belongs to one layer of :data:`LAYERS` (bottom to top); a module may
import only the project layers its layer lists in ``may_import`` (third-party imports are free).
The scripts of ``tests/``, ``benchmarks/`` and ``examples/`` are clients (:data:`CLIENTS`): they
may import every layer, but benchmarks and examples do not import the tests.

:func:`scan` parses every ``import`` and ``from ... import`` of the project with :mod:`ast`
(imports inside functions and ``if TYPE_CHECKING`` blocks included, relative imports resolved)
into an :class:`ImportGraph`; :func:`violations`, :func:`unassigned`, :func:`cycles` and
:func:`stats` read it, :func:`draw` pictures it. ``cosim architecture`` prints all of it and
``tests/test_architecture.py`` fails on any violation, unassigned module or cycle.
"""

from __future__ import annotations

import ast
import textwrap
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.axes import Axes

ROOT = Path(__file__).resolve().parents[1]
"""The project root: the folder holding the packages and the script folders."""

PACKAGES = ("fmu_controller", "fmi_runtime", "plants", "cosim")
"""The importable packages of the project (folders with ``__init__.py`` under :data:`ROOT`)."""


@dataclass(frozen=True)
class Layer:
    """One layer of the import order.

    Parameters
    ----------
    name : str
        Short name used in messages, the table and the picture.
    packages : tuple of str
        Dotted names covered together with everything below them (``"cosim.engine"`` covers
        ``cosim.engine.master``).
    modules : tuple of str
        Dotted names covered exactly, not their submodules (``"cosim"`` is the package
        ``__init__`` only).
    owns : str
        What the layer is responsible for, one line.
    may_import : tuple of str
        Names of the lower layers its modules may import.
    """

    name: str
    packages: tuple[str, ...]
    modules: tuple[str, ...]
    owns: str
    may_import: tuple[str, ...]

    def specificity(self, module: str) -> int:
        """Length of the longest entry covering ``module``, -1 if none covers it."""
        covering = [p for p in self.packages if _within(module, p)]
        covering += [m for m in self.modules if module == m]
        return max((len(name) for name in covering), default=-1)


@dataclass(frozen=True)
class Client:
    """A folder of scripts that may import every layer, except the folders it must not import.

    Parameters
    ----------
    folder : str
        Folder under the project root; its scripts are modules ``folder.stem``.
    must_not_import : tuple of str
        Client folders whose modules it must not import.
    """

    folder: str
    must_not_import: tuple[str, ...] = ()


LAYERS: tuple[Layer, ...] = (
    Layer(
        "math",
        ("fmu_controller",),
        (),
        "the paper's math: parameters, nominal controller, CLF/CBF, QP, the Python component",
        (),
    ),
    Layer(
        "fmi_runtime",
        ("fmi_runtime",),
        (),
        "the shared FMI 2 and FMI 3 C runtime, model description rendering, FMU compile and zip",
        (),
    ),
    Layer(
        "models",
        ("fmu_controller.fmu", "plants"),
        (),
        "the FMU definitions of the controller and of the plants",
        ("math", "fmi_runtime"),
    ),
    Layer(
        "registry",
        ("cosim.fmus", "cosim.codegen"),
        (),
        "the build registry (every FMU) and the one generated-code entry point",
        ("models", "fmi_runtime", "math"),
    ),
    Layer(
        "engine",
        ("cosim.engine",),
        (),
        "the generic FMI 2 / FMI 3 co-simulation masters (fmpy and native) and the result files",
        (),
    ),
    Layer(
        "experiments",
        ("cosim.experiments",),
        (),
        "scenarios, runs, continuous reference, metrics, sweeps, the Python drop-in",
        ("engine", "registry", "models", "math"),
    ),
    Layer(
        "reports",
        ("cosim.reports",),
        (),
        "figures, the study page, the demo report",
        ("experiments", "engine", "registry", "math"),
    ),
    Layer(
        "cli",
        ("cosim.cli", "cosim.commands", "cosim.architecture", "cosim.spelling", "cosim.api"),
        ("cosim", "cosim.__main__"),
        "the `cosim` command, its subcommands, the public Python API, this layer table and "
        "where settings are spelled",
        ("reports", "experiments", "engine", "registry", "models", "fmi_runtime", "math"),
    ),
)
"""The layers from bottom to top. The most specific entry wins: ``fmu_controller.fmu`` is
``models`` although ``fmu_controller`` is ``math``."""

CLIENTS: tuple[Client, ...] = (
    Client("tests"),
    Client("benchmarks", must_not_import=("tests",)),
    Client("examples", must_not_import=("tests",)),
)
"""Script folders outside the layers: they may import any layer."""

_BY_NAME = {layer.name: layer for layer in LAYERS}


@dataclass(frozen=True)
class Import:
    """One import statement naming one project module.

    Parameters
    ----------
    source, target : str
        Dotted names of the importing and the imported module.
    path : Path
        File of ``source``.
    line : int
        Line of the statement in ``path``.
    """

    source: str
    target: str
    path: Path
    line: int

    def where(self, root: Path | None = None) -> str:
        """``path:line``, relative to ``root`` when given."""
        path = self.path.relative_to(root) if root is not None else self.path
        return f"{path}:{self.line}"


@dataclass
class ImportGraph:
    """The project's modules and the imports between them.

    Parameters
    ----------
    root : Path
        Project root the modules were found under.
    files : dict
        Dotted module name -> its file.
    imports : list of Import
        Every import of a project module by a project module (self-imports left out).
    """

    root: Path
    files: dict[str, Path]
    imports: list[Import]

    @property
    def modules(self) -> list[str]:
        """The module names, sorted."""
        return sorted(self.files)

    def edges(self) -> dict[str, set[str]]:
        """Adjacency: module -> the modules it imports (every module present as a key)."""
        adjacency: dict[str, set[str]] = {m: set() for m in self.files}
        for imp in self.imports:
            adjacency[imp.source].add(imp.target)
        return adjacency


@dataclass(frozen=True)
class Violation:
    """An import against the layer order (or of a forbidden client folder).

    Parameters
    ----------
    imp : Import
        The offending import.
    source_layer, target_layer : str
        Layer (or client folder) names of the two ends.
    """

    imp: Import
    source_layer: str
    target_layer: str

    def message(self, root: Path | None = None) -> str:
        """One line naming the file, the line, the edge and the two layers."""
        return (
            f"{self.imp.where(root)}: {self.imp.source} ({self.source_layer}) imports "
            f"{self.imp.target} ({self.target_layer})"
        )


@dataclass(frozen=True)
class Stats:
    """Size figures of an import graph.

    Parameters
    ----------
    modules : int
        Number of modules of the packages (clients not counted).
    clients : int
        Number of client scripts.
    cycles : list of list of str
        The import cycles (see :func:`cycles`).
    largest : str
        The longest module of the packages.
    largest_lines : int
        Its number of lines.
    """

    modules: int
    clients: int
    cycles: list[list[str]]
    largest: str
    largest_lines: int


def _within(module: str, package: str) -> bool:
    """True if ``module`` is ``package`` or below it."""
    return module == package or module.startswith(package + ".")


def layer_of(module: str) -> str | None:
    """Name of the layer of ``module`` (the most specific entry wins), None if no layer covers it.

    Parameters
    ----------
    module : str
        Dotted module name, e.g. ``"cosim.engine.master"``.

    Returns
    -------
    str or None
        The layer name, None for clients and unassigned modules.
    """
    best = max(LAYERS, key=lambda layer: layer.specificity(module))
    return best.name if best.specificity(module) >= 0 else None


def client_of(module: str) -> Client | None:
    """The client folder ``module`` is a script of, None if it is not a client."""
    return next((c for c in CLIENTS if _within(module, c.folder)), None)


def _module_files(root: Path) -> dict[str, Path]:
    """Dotted name -> file for every ``.py`` of the packages and the client folders."""
    files: dict[str, Path] = {}
    for top in (*PACKAGES, *(c.folder for c in CLIENTS)):
        for path in sorted((root / top).rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            files[".".join(parts)] = path
    return files


def _resolve_absolute(name: str, importer: str, files: dict[str, Path]) -> str | None:
    """The project module an absolute ``import name`` loads, None if it is not the project's.

    A dotted name resolves to its longest prefix that is a module (``tests.helpers`` too: the
    client folders import as namespace packages from the root). Client scripts run with their
    folder on ``sys.path`` (``tests/`` too, through ``sys.path.insert``), so a bare name that is
    a script of a client folder resolves to it, the importer's own folder first.
    """
    parts = name.split(".")
    for end in range(len(parts), 0, -1):
        candidate = ".".join(parts[:end])
        if candidate in files:
            return candidate
    own = importer.split(".")[0]
    folders = sorted((c.folder for c in CLIENTS), key=lambda folder: folder != own)
    return next((f"{folder}.{name}" for folder in folders if f"{folder}.{name}" in files), None)


def _base_package(importer: str, level: int, files: dict[str, Path]) -> str:
    """The package a relative import of ``level`` dots in ``importer`` starts from."""
    parts = importer.split(".")
    package = parts if files[importer].name == "__init__.py" else parts[:-1]
    if level > len(package):
        raise ValueError(f"{importer}: relative import beyond the top-level package")
    return ".".join(package[: len(package) - (level - 1)])


def _targets(node: ast.AST, importer: str, files: dict[str, Path]) -> Iterator[str]:
    """The project modules one ``import`` / ``from ... import`` node loads."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            target = _resolve_absolute(alias.name, importer, files)
            if target is not None:
                yield target
        return
    assert isinstance(node, ast.ImportFrom)
    if node.level:
        base = _base_package(importer, node.level, files)
        module = f"{base}.{node.module}" if node.module else base
        if module not in files:
            return
    else:
        module = _resolve_absolute(node.module or "", importer, files)
        if module is None:
            return
    for alias in node.names:
        submodule = f"{module}.{alias.name}"
        yield submodule if submodule in files else module


def _parse(module: str, files: dict[str, Path]) -> list[Import]:
    """Every import of a project module in the file of ``module``, at any depth of the tree."""
    path = files[module]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    return [
        Import(module, target, path, node.lineno)
        for node in ast.walk(tree)
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for target in dict.fromkeys(_targets(node, module, files))
        if target != module
    ]


def scan(root: Path | str = ROOT) -> ImportGraph:
    """Parse every module of the project under ``root`` into its import graph.

    Parameters
    ----------
    root : Path or str
        Project root holding the packages of :data:`PACKAGES` and the client folders.

    Returns
    -------
    ImportGraph
        The modules and every import between project modules, sorted by file and line.
    """
    root = Path(root)
    files = _module_files(root)
    imports = [imp for module in sorted(files) for imp in _parse(module, files)]
    return ImportGraph(root, files, sorted(imports, key=lambda i: (str(i.path), i.line, i.target)))


def unassigned(graph: ImportGraph) -> list[str]:
    """Modules covered neither by a layer nor by a client folder: they need a layer."""
    return [m for m in graph.modules if layer_of(m) is None and client_of(m) is None]


def _group(module: str) -> str:
    """Layer name of ``module``, its client folder for scripts, ``"unassigned"`` otherwise."""
    client = client_of(module)
    return client.folder if client is not None else layer_of(module) or "unassigned"


def _violation(imp: Import) -> Violation | None:
    """The violation ``imp`` makes, None if the layer order allows it."""
    client = client_of(imp.source)
    if client is not None:
        target_client = client_of(imp.target)
        if target_client is not None and target_client.folder in client.must_not_import:
            return Violation(imp, client.folder, target_client.folder)
        return None
    source, target = layer_of(imp.source), layer_of(imp.target)
    if source is None or target == source:
        return None  # an unassigned source is reported by unassigned()
    if target not in _BY_NAME[source].may_import:
        return Violation(imp, source, _group(imp.target))
    return None


def violations(graph: ImportGraph) -> list[Violation]:
    """Every import against :data:`LAYERS` or :data:`CLIENTS`, in file and line order.

    Imports within one layer are allowed (cycles are :func:`cycles`' business); a layered module
    importing a client script or an unassigned module is a violation.
    """
    return [v for v in map(_violation, graph.imports) if v is not None]


def cycles(graph: ImportGraph) -> list[list[str]]:
    """The import cycles: strongly connected components of more than one module (Tarjan).

    Returns
    -------
    list of list of str
        Each component's modules sorted, the components sorted by their first module.
    """
    adjacency = graph.edges()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:  # recursion depth <= number of modules
        index[node] = low[node] = len(index)
        stack.append(node)
        for child in sorted(adjacency[node]):
            if child not in index:
                visit(child)
                low[node] = min(low[node], low[child])
            elif child in stack:
                low[node] = min(low[node], index[child])
        if low[node] == index[node]:
            cut = stack.index(node)
            found.append(sorted(stack[cut:]))
            del stack[cut:]

    for node in sorted(adjacency):
        if node not in index:
            visit(node)
    return sorted(c for c in found if len(c) > 1)


def stats(graph: ImportGraph) -> Stats:
    """Module count, client count, cycles and the longest module of the packages of ``graph``."""
    modules = [m for m in graph.modules if client_of(m) is None]
    lines = {m: len(graph.files[m].read_text(encoding="utf-8").splitlines()) for m in modules}
    largest = max(modules, key=lines.__getitem__)
    clients = len(graph.files) - len(modules)
    return Stats(len(modules), clients, cycles(graph), largest, lines[largest])


def largest(graph: ImportGraph, n: int = 8) -> list[tuple[str, int]]:
    """The ``n`` longest modules of the packages of ``graph`` and their line counts."""
    modules = [m for m in graph.modules if client_of(m) is None]
    lines = {m: len(graph.files[m].read_text(encoding="utf-8").splitlines()) for m in modules}
    return sorted(lines.items(), key=lambda item: -item[1])[:n]


def table() -> str:
    """The layer table as Markdown, top layer first (the order of docs/architecture.md)."""
    rows = ["| layer | modules | owns | may import |", "|---|---|---|---|"]
    for layer in reversed(LAYERS):
        names = [f"`{p}`" for p in layer.packages]
        names += [f"`{m}` (not its submodules)" for m in layer.modules]
        allowed = ", ".join(layer.may_import) or "no other layer"
        rows.append(f"| {layer.name} | {', '.join(names)} | {layer.owns} | {allowed} |")
    for client in CLIENTS:
        banned = ", ".join(f"not {f}/" for f in client.must_not_import)
        allowed = "every layer" + (f"; {banned}" if banned else "")
        rows.append(f"| client | `{client.folder}/` | scripts | {allowed} |")
    return "\n".join(rows)


def clean(graph: ImportGraph) -> bool:
    """True if ``graph`` has no violation, no cycle and no unassigned module."""
    return not (violations(graph) or cycles(graph) or unassigned(graph))


def report(graph: ImportGraph) -> list[str]:
    """The lines ``cosim architecture`` prints after the table: stats, cycles, problems."""
    figures = stats(graph)
    lines = [
        f"modules: {figures.modules} in the packages, {figures.clients} client scripts",
        f"import edges: {len({(i.source, i.target) for i in graph.imports})}",
        f"cycles: {len(figures.cycles)}",
        *(f"  cycle: {' <-> '.join(c)}" for c in figures.cycles),
        f"largest module: {figures.largest} ({figures.largest_lines} lines)",
        "largest modules: " + ", ".join(f"{m} ({n})" for m, n in largest(graph)),
    ]
    found = violations(graph)
    lines.append(f"violations: {len(found)}")
    lines += [f"  {v.message(graph.root)}" for v in found]
    missing = unassigned(graph)
    lines.append(f"unassigned modules: {len(missing)}")
    lines += [f"  {m} ({graph.files[m].relative_to(graph.root)})" for m in missing]
    return lines


_BOX_W, _BOX_H, _GAP, _LINE_H, _MARGIN, _PER_LINE = 1.75, 0.44, 0.3, 0.8, 2.3, 7
"""Picture geometry in inches: box size, gap between boxes, height of one line of boxes, left
margin for the band names; and the most boxes on one line of a band."""

_COLOURS = ("#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#17becf", "#bcbd22", "#7f7f7f", "#e377c2")
"""Arrow colour per layer of the importing module, bottom to top."""


def _box(module: str) -> str:
    """The box ``module`` is drawn in: its own, or its client folder's (``"tests/"``)."""
    client = client_of(module)
    return f"{client.folder}/" if client is not None else module


def _bands(graph: ImportGraph) -> list[tuple[str, list[str]]]:
    """(band name, boxes) from bottom to top: one band per layer, then clients and unassigned."""
    bands = [
        (layer.name, [m for m in graph.modules if layer_of(m) == layer.name]) for layer in LAYERS
    ]
    bands.append(("clients", [f"{c.folder}/" for c in CLIENTS]))
    missing = unassigned(graph)
    return bands + ([("unassigned", missing)] if missing else [])


def _arrows(graph: ImportGraph) -> dict[tuple[str, str], tuple[str, float]]:
    """(box, box) -> (colour, line width) of every arrow of the picture.

    Red against the layer order, orange within a cycle, else the colour of the importer's layer.
    A client's imports of the layers are left out.
    """
    bad = {(v.imp.source, v.imp.target) for v in violations(graph)}
    cyclic = {m: i for i, c in enumerate(cycles(graph)) for m in c}
    colour = {layer.name: _COLOURS[i % len(_COLOURS)] for i, layer in enumerate(LAYERS)}
    arrows: dict[tuple[str, str], tuple[str, float]] = {}
    for imp in graph.imports:
        key = _box(imp.source), _box(imp.target)
        if key[0] == key[1] or (key[0].endswith("/") and not key[1].endswith("/")):
            continue
        if (imp.source, imp.target) in bad:
            arrows[key] = ("#d62728", 2.2)
        elif cyclic.get(imp.source, -1) == cyclic.get(imp.target, -2):
            arrows[key] = ("#ff7f0e", 2.2)
        else:
            arrows.setdefault(key, (colour.get(_group(imp.source), "#7f7f7f"), 0.9))
    return arrows


def _order(bands: list[tuple[str, list[str]]], arrows: Iterable[tuple[str, str]]) -> None:
    """Reorder the boxes of each band in place by the mean position of their neighbours.

    In a band of several lines, the modules most imported from other bands go on the top line.
    """
    neighbours: dict[str, list[str]] = {}
    for source, target in arrows:
        neighbours.setdefault(source, []).append(target)
        neighbours.setdefault(target, []).append(source)
    band_of = {box: name for name, boxes in bands for box in boxes}
    for _ in range(8):
        place = {b: (i + 0.5) / len(boxes) for _, boxes in bands for i, b in enumerate(boxes)}
        for _, boxes in bands:
            boxes.sort(key=lambda b: _mean([place[n] for n in neighbours.get(b, [])], place[b]))
    for name, boxes in bands:
        outside = Counter(t for s, t in arrows if band_of[t] == name and band_of[s] != name)
        ranked = sorted(boxes, key=lambda b: -outside[b])
        lines = [ranked[i : i + _PER_LINE] for i in range(0, len(ranked), _PER_LINE)]
        boxes[:] = [b for line in lines for b in sorted(line, key=boxes.index)]


def _mean(values: list[float], default: float) -> float:
    """Mean of ``values``, ``default`` for none."""
    return sum(values) / len(values) if values else default


def _label(box: str, graph: ImportGraph) -> tuple[str, str]:
    """(package line, name line) of a box: ``("cosim.engine.", "master")``."""
    if box.endswith("/"):
        return "client scripts", f"{box} ({sum(_box(m) == box for m in graph.files)})"
    if graph.files[box].name == "__init__.py":
        return f"{box}.", "__init__"
    package, _, name = box.rpartition(".")
    return f"{package}." if package else "", name


def draw(graph: ImportGraph, path: Path | str) -> Path:
    """Picture ``graph`` as a PNG: the layers as bands (bottom to top), one box per module.

    Arrows point from the importing to the imported module. Client scripts are one box per
    folder and their imports of the layers are not drawn (they may import every layer).
    Violations are red, imports within a cycle orange.

    Parameters
    ----------
    graph : ImportGraph
        From :func:`scan`.
    path : Path or str
        PNG file to write (its folder is created).

    Returns
    -------
    Path
        The file written.
    """
    from matplotlib.figure import Figure

    bands, arrows = _bands(graph), _arrows(graph)
    _order(bands, arrows)
    heights = [-(-max(len(boxes), 1) // _PER_LINE) * _LINE_H + 0.4 for _, boxes in bands]
    width, height = _MARGIN + _PER_LINE * (_BOX_W + _GAP), sum(heights) + 0.4
    fig = Figure(figsize=(width, height))
    ax = fig.add_axes((0, 0, 1, 1), xlim=(0, width), ylim=(0, height))
    ax.axis("off")
    centres: dict[str, tuple[float, float]] = {}
    for index, (name, boxes) in enumerate(bands):
        bottom = sum(heights[:index])
        centres |= _draw_band(ax, (index, bottom, heights[index]), name, boxes, graph)
    _draw_arrows(ax, arrows, centres)
    legend = (
        "arrow: importer -> imported, in the colour of the importer's layer name;  red: against "
        "the layer order;  orange: part of a cycle;  clients' imports of the layers not drawn"
    )
    ax.text(width / 2, height - 0.2, legend, ha="center", va="center", fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


def _draw_band(
    ax: Axes, where: tuple[int, float, float], name: str, boxes: list[str], graph: ImportGraph
) -> dict[str, tuple[float, float]]:
    """Draw one band at (index, bottom, height); return the centre of each of its boxes.

    The band shows its name, the layers it may import and its boxes, on lines of at most
    ``_PER_LINE``.
    """
    from matplotlib.patches import FancyBboxPatch, Rectangle

    index, bottom, height = where
    width = _MARGIN + _PER_LINE * (_BOX_W + _GAP)
    shade = "#e8eff8" if index % 2 else "#f7f7f7"
    ax.add_patch(Rectangle((0, bottom), width, height, color=shade, zorder=0))
    colour = _COLOURS[index % len(_COLOURS)] if name in _BY_NAME else "black"
    ax.text(0.15, bottom + height - 0.2, name, fontsize=12, weight="bold", va="top", color=colour)
    if name in _BY_NAME:
        allowed = ", ".join(_BY_NAME[name].may_import) or "no other layer"
        text = textwrap.fill(f"may import: {allowed}", 30)
        ax.text(0.15, bottom + height - 0.45, text, fontsize=7.5, va="top", color="#444")
    centres = {}
    for i, box in enumerate(boxes):
        line, column = divmod(i, _PER_LINE)
        on_line = min(_PER_LINE, len(boxes) - line * _PER_LINE)
        x = _MARGIN + (_PER_LINE - on_line + 2 * column) * (_BOX_W + _GAP) / 2 + _GAP / 2
        y = bottom + height - 0.4 - line * _LINE_H
        centres[box] = (x + _BOX_W / 2, y)
        corner = (x, y - _BOX_H / 2)
        frame = FancyBboxPatch(corner, _BOX_W, _BOX_H, "round,pad=0.02", fc="white", zorder=3)
        ax.add_patch(frame)
        package, module = _label(box, graph)
        ax.text(x + _BOX_W / 2, y + 0.06, package, fontsize=7, ha="center", color="#555", zorder=4)
        ax.text(
            x + _BOX_W / 2, y - 0.13, module, fontsize=9.5, ha="center", weight="bold", zorder=4
        )
    return centres


def _draw_arrows(ax: Axes, arrows: dict, centres: dict[str, tuple[float, float]]) -> None:
    """Draw the arrows, their ends spread along the box sides.

    An arrow leaves the bottom of a box for the top of a lower one (the reverse upwards) and
    bends below the boxes between two boxes of one line.
    """
    from matplotlib.patches import FancyArrowPatch

    ends = _ends(arrows, centres)
    for (source, target), (colour, width) in arrows.items():
        start, end = ends[source, target, 0], ends[source, target, 1]
        bend = 0.6 / (end[0] - start[0]) if start[1] == end[1] else 0.0
        look = {"alpha": 0.95, "zorder": 5} if width > 1 else {"alpha": 0.6, "zorder": 2}
        arrow = FancyArrowPatch(
            start, end, arrowstyle="-|>", mutation_scale=9, connectionstyle=f"arc3,rad={bend}"
        )
        arrow.set(color=colour, lw=width, **look)
        ax.add_patch(arrow)


def _ends(arrows: Iterable[tuple[str, str]], centres: dict[str, tuple[float, float]]) -> dict:
    """(source, target, 0 or 1) -> start or end point of the arrow, spread along the box side."""
    sides: dict[tuple[str, bool], list[tuple[float, tuple[str, str, int]]]] = {}
    for source, target in arrows:
        (xs, ys), (xt, yt) = centres[source], centres[target]
        sides.setdefault((source, yt > ys), []).append((xt, (source, target, 0)))
        sides.setdefault((target, yt < ys), []).append((xs, (source, target, 1)))
    ends = {}
    for (box, top), items in sides.items():
        x, y = centres[box]
        y += (_BOX_H / 2 + 0.03) * (1 if top else -1)
        for i, (_, key) in enumerate(sorted(items)):
            ends[key] = (x + _BOX_W * 0.8 * ((i + 0.5) / len(items) - 0.5), y)
    return ends
