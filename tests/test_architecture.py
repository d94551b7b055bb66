"""The layer order of cosim/architecture.py holds for the whole tree, and its parser is right.

The first tests read the project itself: no cycle, no import against the layer order, no module
without a layer, no test module imported by benchmarks/ or examples/. The others run the parser
on small synthetic trees, so that the first ones cannot pass because nothing was found.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from cosim import architecture
from cosim.architecture import LAYERS, ImportGraph, cycles, layer_of, scan, violations
from cosim.cli import main


@pytest.fixture(scope="module")
def project() -> ImportGraph:
    """The import graph of this tree."""
    return scan()


def _write(root: Path, files: dict[str, str]) -> Path:
    """Write ``files`` (relative path -> source) under ``root``; return ``root``."""
    for name, source in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(source), encoding="utf-8")
    return root


def _edges(graph: ImportGraph) -> set[tuple[str, str]]:
    """The (importer, imported) pairs of ``graph``."""
    return {(imp.source, imp.target) for imp in graph.imports}


def _within(module: str, package: str) -> bool:
    """True if ``module`` is ``package`` or one of its submodules."""
    return module == package or module.startswith(package + ".")


# --- the project --------------------------------------------------------------------------------


def test_no_import_cycle(project: ImportGraph) -> None:
    assert cycles(project) == []


def test_no_import_against_the_layer_order(project: ImportGraph) -> None:
    assert [v.message(project.root) for v in violations(project)] == []


def test_every_module_has_a_layer(project: ImportGraph) -> None:
    assert architecture.unassigned(project) == []


def test_benchmarks_and_examples_import_no_test_module(project: ImportGraph) -> None:
    found = [
        f"{imp.where(project.root)} {imp.target}"
        for imp in project.imports
        if imp.source.split(".")[0] in ("benchmarks", "examples") and _within(imp.target, "tests")
    ]
    assert found == []


@pytest.mark.parametrize("package", ["fmi_runtime", "cosim.engine"])
def test_generic_layers_import_nothing_of_the_project(project: ImportGraph, package: str) -> None:
    inside = [imp for imp in project.imports if _within(imp.source, package)]
    assert inside, f"no import of {package} found: the scan missed them"
    leaving = [
        f"{i.where(project.root)} {i.target}" for i in inside if not _within(i.target, package)
    ]
    assert leaving == []


def test_the_scan_sees_the_whole_project(project: ImportGraph) -> None:
    for module in ("fmu_controller.params", "fmi_runtime.build", "plants", "cosim.cli"):
        assert module in project.files
    assert ("cosim.commands.build", "cosim.fmus") in _edges(project)  # inside a function
    assert any(imp.source.startswith("benchmarks.") for imp in project.imports)
    assert len(project.files) > 40 and len(project.imports) > 100


def test_the_cli_prints_the_table_and_the_figures(capsys: pytest.CaptureFixture[str]) -> None:
    main(["architecture"])
    out = capsys.readouterr().out
    for layer in LAYERS:
        assert f"| {layer.name} |" in out
    assert "modules: " in out and "cycles: " in out and "largest module: " in out


# --- the layer table ----------------------------------------------------------------------------


def test_each_layer_imports_only_layers_below_it() -> None:
    names = [layer.name for layer in LAYERS]
    for index, layer in enumerate(LAYERS):
        assert all(names.index(name) < index for name in layer.may_import), layer.name


def test_docs_show_the_table_and_the_command_of_the_picture() -> None:
    page = (architecture.ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert architecture.table() in page
    assert "cosim architecture --graph docs/figures/architecture.png" in page


@pytest.mark.parametrize(
    ("module", "layer"),
    [
        ("fmu_controller", "math"),
        ("fmu_controller.params", "math"),
        ("fmu_controller.fmu", "models"),  # the most specific entry wins
        ("plants.build", "models"),
        ("fmi_runtime.description", "fmi_runtime"),
        ("cosim.fmus", "registry"),
        ("cosim.codegen", "registry"),
        ("cosim.engine.master", "engine"),
        ("cosim.experiments.scenarios", "experiments"),
        ("cosim.reports.study", "reports"),
        ("cosim", "cli"),
        ("cosim.cli", "cli"),
        ("cosim.architecture", "cli"),
        ("cosim.new_module", None),  # the package __init__ covers no submodule
        ("tests.helpers", None),
    ],
)
def test_layer_of(module: str, layer: str | None) -> None:
    assert layer_of(module) == layer


# --- the parser on synthetic trees --------------------------------------------------------------

_TREE = {
    "fmu_controller/__init__.py": "",
    "fmu_controller/params.py": "import numpy\nLIMIT = 1\n",
    "fmu_controller/qp.py": """\
        from typing import TYPE_CHECKING

        if TYPE_CHECKING:
            from fmu_controller import params
        """,
    "cosim/__init__.py": "",
    "cosim/engine/__init__.py": "",
    "cosim/engine/master.py": """\
        import math


        def run():
            from cosim.experiments import scenarios
            return scenarios
        """,
    "cosim/experiments/__init__.py": "from fmu_controller.params import LIMIT\n",
    "cosim/experiments/scenarios.py": """\
        from . import run
        from ..engine import master
        from cosim.experiments import LIMIT
        """,
    "cosim/experiments/run.py": "import cosim.experiments.scenarios as scenarios\n",
    "tests/helpers.py": "from cosim.engine import master\n",
    "benchmarks/bench.py": "import sys\n\nfrom helpers import random_states\n",
    "examples/demo.py": "import tests.helpers\n",
}


@pytest.fixture
def tree(tmp_path: Path) -> ImportGraph:
    """The graph of a small tree with one of each case."""
    return scan(_write(tmp_path, _TREE))


def test_modules_are_named_by_their_path(tree: ImportGraph) -> None:
    assert tree.modules == sorted(
        [
            "benchmarks.bench",
            "cosim",
            "cosim.engine",
            "cosim.engine.master",
            "cosim.experiments",
            "cosim.experiments.run",
            "cosim.experiments.scenarios",
            "examples.demo",
            "fmu_controller",
            "fmu_controller.params",
            "fmu_controller.qp",
            "tests.helpers",
        ]
    )


def test_function_level_import_found(tree: ImportGraph) -> None:
    [imp] = [i for i in tree.imports if i.source == "cosim.engine.master"]
    assert (imp.target, imp.line) == ("cosim.experiments.scenarios", 5)


def test_type_checking_import_found(tree: ImportGraph) -> None:
    assert ("fmu_controller.qp", "fmu_controller.params") in _edges(tree)


def test_relative_imports_resolved(tree: ImportGraph) -> None:
    targets = {i.target for i in tree.imports if i.source == "cosim.experiments.scenarios"}
    # `from . import run` is the submodule; `from cosim.experiments import LIMIT` the package
    assert targets == {"cosim.experiments.run", "cosim.engine.master", "cosim.experiments"}


def test_third_party_imports_left_out(tree: ImportGraph) -> None:
    assert not [i for i in tree.imports if i.target.split(".")[0] in ("numpy", "math", "sys")]


def test_test_scripts_resolved_by_bare_and_dotted_name(tree: ImportGraph) -> None:
    assert ("benchmarks.bench", "tests.helpers") in _edges(tree)  # tests/ on sys.path
    assert ("examples.demo", "tests.helpers") in _edges(tree)  # namespace package tests


def test_cycle_detected(tree: ImportGraph) -> None:
    assert cycles(tree) == [
        ["cosim.engine.master", "cosim.experiments.run", "cosim.experiments.scenarios"]
    ]


def test_violations_name_the_layers_the_file_and_the_line(tree: ImportGraph) -> None:
    found = {(v.imp.source, v.imp.target): v for v in violations(tree)}
    assert set(found) == {
        ("cosim.engine.master", "cosim.experiments.scenarios"),
        ("benchmarks.bench", "tests.helpers"),
        ("examples.demo", "tests.helpers"),
    }
    engine = found["cosim.engine.master", "cosim.experiments.scenarios"]
    assert (engine.source_layer, engine.target_layer) == ("engine", "experiments")
    assert engine.message(tree.root) == (
        "cosim/engine/master.py:5: cosim.engine.master (engine) imports "
        "cosim.experiments.scenarios (experiments)"
    )
    bench = found["benchmarks.bench", "tests.helpers"]
    assert bench.imp.where(tree.root) == "benchmarks/bench.py:3"
    assert (bench.source_layer, bench.target_layer) == ("benchmarks", "tests")


def test_unassigned_module_reported(tmp_path: Path) -> None:
    graph = scan(_write(tmp_path, {"cosim/__init__.py": "", "cosim/stray.py": ""}))
    assert architecture.unassigned(graph) == ["cosim.stray"]
    assert not architecture.clean(graph)


def test_stats(tree: ImportGraph) -> None:
    figures = architecture.stats(tree)
    assert (figures.modules, figures.clients, len(figures.cycles)) == (9, 3, 1)
    assert (figures.largest, figures.largest_lines) == ("cosim.engine.master", 6)


def test_check_exits_1_on_a_problem_and_0_on_a_clean_tree(
    tmp_path: Path, tree: ImportGraph
) -> None:
    assert main(["architecture", "--root", str(tree.root), "--check"]) == 1
    assert main(["architecture", "--root", str(tree.root)]) == 0
    clean = _write(
        tmp_path / "clean",
        {
            "fmu_controller/__init__.py": "",
            "fmu_controller/params.py": "",
            "cosim/__init__.py": "",
            "cosim/experiments/__init__.py": "from fmu_controller import params\n",
            "tests/helpers.py": "import cosim.experiments\n",
        },
    )
    assert architecture.clean(scan(clean))
    assert main(["architecture", "--root", str(clean), "--check"]) == 0


def test_graph_drawn(tree: ImportGraph, tmp_path: Path) -> None:
    path = architecture.draw(tree, tmp_path / "out" / "graph.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_option_settings_are_spelled_only_in_their_homes() -> None:
    """Adding a setting is the record, the math and the C kernel (docs/architecture.md):
    no other hand-written module spells an option setting's name."""
    from cosim import spelling

    found = spelling.spellings()
    for name in spelling.GUARDED:
        assert len(found[name]) <= 5, (name, found[name])
        assert [f for f in found[name] if not spelling.at_home(f)] == [], name


def test_spellings_find_a_name_outside_its_homes(tmp_path: Path) -> None:
    from cosim import spelling

    for folder in ("fmu_controller", "cosim"):
        (tmp_path / folder).mkdir()
    (tmp_path / "fmu_controller" / "settings.py").write_text("margin_mode = 0\n")
    (tmp_path / "cosim" / "report.py").write_text("x = row['margin_mode']\n")
    (tmp_path / "cosim" / "made.py").write_text("# generated: do not edit\nmargin_mode = 1\n")
    found = spelling.spellings(tmp_path)
    assert found["margin_mode"] == ["fmu_controller/settings.py", "cosim/report.py"]
    assert found["deadlock_mode"] == []
    assert any("outside its homes: cosim/report.py" in line for line in spelling.report(tmp_path))


def test_study_entry_points_name_existing_functions() -> None:
    import importlib

    from cosim import spelling
    from cosim.experiments.plans import ENTRY_POINTS

    for _, _, where in ENTRY_POINTS:
        module, _, attr = (
            where.partition(".SweepGrid.")
            if ".SweepGrid." in where
            else (where.rpartition(".")[0], ".", where.rpartition(".")[2])
        )
        target = importlib.import_module(module)
        target = target.SweepGrid if ".SweepGrid." in where else target
        assert callable(getattr(target, attr)), where
    assert len(spelling.entry_points()) == len(ENTRY_POINTS) + 1


def test_readme_layout_lists_every_top_level_folder() -> None:
    """Every tracked top-level folder has a row in the README's layout table."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    files = subprocess.run(
        ["git", "ls-files"], cwd=root, capture_output=True, text=True, check=True
    ).stdout.split()
    folders = {f.split("/")[0] for f in files if "/" in f and not f.startswith(".")}
    readme = (root / "README.md").read_text(encoding="utf-8")
    missing = [d for d in sorted(folders) if f"| `{d}/` |" not in readme]
    assert missing == [], missing


def test_a_plain_word_setting_counts_in_code_forms_not_in_prose() -> None:
    from cosim import spelling

    word = spelling.pattern("barrier")
    for code in ('sc.replace(barrier=1)', 'values["barrier"]', "s.barrier", "--barrier 1"):
        assert word.search(code), code
    for prose in ("the faded barrier (B = 1/h)", "barrier: the paper's", "barriers"):
        assert not word.search(prose), prose
    assert spelling.pattern("margin_mode").search("the margin_mode of a run")
