"""The layer rule of docs/ARCHITECTURE.md, read from the source with ``ast``.

Every import of ``src/twinnav`` counts: top level and inside functions, ``import x`` and
``from x import y``, relative ones resolved. A module may import its own package and the layers
below it, never one above nor (outside the foundation) a sibling package of its own layer. At top
level, no two modules may import each other round a circle. Function-local imports are kept for
optional extras (a module whose import chain reaches one) and for the few listed below.
"""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "twinnav"

# Bottom to top. A package imports its own modules, lower layers, and, in the foundation only,
# the other foundation modules (a cycle among those is caught by the cycle test).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "io", "types", "yamlfiles", "outputs", "interrupts"),
    ("planning",),
    ("sim",),
    ("envs",),
    ("agent", "robots"),
    ("twin", "human", "runlog"),
    ("dashboard",),
    ("experiments",),
    ("cli",),
)
FOUNDATION = 0
ROOT = "twinnav"
# The package root holds ``__version__`` and registers the Gymnasium ids, so it imports envs and
# stands just above it; importing it from anywhere is no upward step, since Python runs it
# before any ``twinnav.x`` anyway (writers and checkpoints read ``twinnav.__version__``).
ROOT_LAYER = 3.5

# Imports kept inside functions because the module they reach needs an optional extra.
OPTIONAL_EXTRAS = (
    "cyclonedds",
    "mcap",
    "mcap_ros2",
    "starlette",
    "uvicorn",
    "onnx",
    "onnxruntime",
    "irsim",
    "stable_baselines3",
    "ray",
    "matplotlib",
    "torch.utils.tensorboard",
    "playwright",
    "tqdm",
    "imageio_ffmpeg",
)
# Function-local imports of nothing optional, each with why it stays: file -> (modules, reason).
LOCAL_IMPORTS_KEPT: dict[str, tuple[frozenset[str], str]] = {
    "twinnav/dashboard/__init__.py": (
        frozenset({"twinnav.dashboard.server"}),
        "lazy __getattr__: the dashboard's state and mailbox load without the web server",
    ),
    "twinnav/human/operators.py": (
        frozenset({"twinnav.human.terminal"}),
        "termios is POSIX only: scripted and web operators build where no terminal exists",
    ),
    "twinnav/robots/robot_sim.py": (
        frozenset({"twinnav.robots.simulated"}),
        "the CLI's parser reads robot_sim's options: the simulator (numba) loads only when"
        " robot-sim runs, not at every command's start (`twinnav --help` included)",
    ),
    "twinnav/experiments/bench_sim.py": (
        frozenset(
            {
                "numpy",
                "twinnav.envs.config",
                "twinnav.envs.lidar_nav",
                "twinnav.envs.vector",
                "twinnav.robots.irsim_world",
            }
        ),
        "each measurement runs in a fresh process that loads one simulator only, so the peak"
        " memory it reports is that simulator's (docs/PERFORMANCE.md)",
    ),
}


def _kept(imp: Import) -> bool:
    targets, _reason = LOCAL_IMPORTS_KEPT.get(imp.path, (frozenset(), ""))
    return imp.target in targets


@dataclass(frozen=True)
class Import:
    """One import statement's target module, where it stands and whether it runs at import."""

    source: str  # importing module, dotted
    target: str  # imported module, dotted (a ``from m import name`` names m.name if a module)
    path: str  # file, relative to src/
    line: int
    top_level: bool  # runs when the module is imported (module body, not TYPE_CHECKING)
    local: bool  # inside a function or class body


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def is_module(dotted: str) -> bool:
    base = SRC.joinpath(*dotted.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _module_level(body: list[ast.stmt], typing: bool, into: dict[int, bool]) -> dict[int, bool]:
    """Statements of the module body, into ifs and trys but not functions: id -> runs at import
    (False under ``if TYPE_CHECKING:``)."""
    for stmt in body:
        into[id(stmt)] = not typing
        if isinstance(stmt, ast.If):
            inner = typing or _is_type_checking(stmt)
            _module_level(stmt.body, inner, into)
            _module_level(stmt.orelse, typing, into)
        elif isinstance(stmt, ast.Try):
            for part in (stmt.body, stmt.orelse, stmt.finalbody):
                _module_level(part, typing, into)
            for handler in stmt.handlers:
                _module_level(handler.body, typing, into)
    return into


def _targets(node: ast.Import | ast.ImportFrom, path: Path, source: str) -> list[str]:
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    module = node.module or ""
    if node.level:
        package = source if path.name == "__init__.py" else source.rpartition(".")[0]
        parts = package.split(".")
        base = ".".join(parts[: len(parts) - node.level + 1])
        module = f"{base}.{module}" if module else base
    named = [f"{module}.{alias.name}" for alias in node.names]
    subs = [m for m in named if module.startswith(ROOT) and is_module(m)]
    return subs if len(subs) == len(named) else [module, *subs]


@functools.cache
def all_imports() -> tuple[Import, ...]:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        source = module_name(path)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        level = _module_level(tree.body, False, {})
        rel = str(path.relative_to(SRC))
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                runs, local = level.get(id(node), False), id(node) not in level
                for target in _targets(node, path, source):
                    found.append(Import(source, target, rel, node.lineno, runs, local))
    return tuple(found)


def package_of(module: str) -> str:
    """``twinnav.sim.world`` -> ``sim``; the package root -> ``twinnav``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ROOT


def layer_of(package: str) -> float:
    if package == ROOT:
        return ROOT_LAYER
    for level, packages in enumerate(LAYERS):
        if package in packages:
            return level
    raise AssertionError(f"twinnav.{package} is in no layer: add it to LAYERS and the docs")


def violation(imp: Import) -> str | None:
    """Why this import breaks the layer rule, or None."""
    if imp.target == ROOT:
        return None
    mine, theirs = package_of(imp.source), package_of(imp.target)
    if mine == theirs:
        return None
    low, high = layer_of(mine), layer_of(theirs)
    if high < low or (high == low == FOUNDATION):
        return None
    what = "a higher layer" if high > low else "a sibling of its layer"
    return f"{imp.path}:{imp.line}: {mine} (layer {low}) imports {theirs} (layer {high}), {what}"


def twinnav_imports() -> list[Import]:
    return [imp for imp in all_imports() if imp.target.split(".")[0] == ROOT]


def test_the_reader_sees_imports_of_every_kind():
    imports = twinnav_imports()
    assert len({imp.path for imp in imports}) > 80
    assert any(imp.local for imp in imports), "no function-local import found"
    assert any(not imp.local and not imp.top_level for imp in imports), "no TYPE_CHECKING seen"
    relative = [imp for imp in imports if imp.path == "twinnav/dashboard/__init__.py"]
    assert relative, "twinnav.dashboard's own imports not seen"


def test_a_module_imports_only_layers_below_its_own():
    broken = [why for imp in twinnav_imports() if (why := violation(imp))]
    assert not broken, "layer rule broken (docs/ARCHITECTURE.md, Layers):\n" + "\n".join(broken)


def test_every_package_is_in_a_layer():
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    modules = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    for name in packages | modules:
        layer_of(name)


def test_the_rule_refuses_an_upward_and_a_sibling_import():
    up = Import("twinnav.sim.world", "twinnav.agent.td3", "twinnav/sim/world.py", 1, True, False)
    side = Import("twinnav.twin.retrain", "twinnav.human.keys", "twinnav/twin/x.py", 2, True, False)
    down = Import("twinnav.cli.sim", "twinnav.sim.world", "twinnav/cli/sim.py", 3, False, True)
    assert "sim (layer 2) imports agent (layer 4)" in violation(up)
    assert "twinnav/sim/world.py:1" in violation(up)
    assert "sibling" in violation(side)
    assert violation(down) is None


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of the graph, or None (iterative depth-first search)."""
    state: dict[str, int] = {}
    for start in sorted(graph):
        if start in state:
            continue
        stack = [(start, iter(sorted(graph[start])))]
        trail = [start]
        state[start] = 1
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                state[node] = 2
                stack.pop()
                trail.pop()
            elif state.get(child) == 1:
                return [*trail[trail.index(child) :], child]
            elif child not in state:
                state[child] = 1
                trail.append(child)
                stack.append((child, iter(sorted(graph.get(child, ())))))
    return None


def test_no_import_circle_at_top_level():
    graph: dict[str, set[str]] = {}
    for imp in twinnav_imports():
        if imp.top_level and imp.target != imp.source and is_module(imp.target):
            graph.setdefault(imp.source, set()).add(imp.target)
    assert len(graph) > 80
    circle = _cycle(graph)
    assert circle is None, "import circle: " + " -> ".join(circle)


def test_the_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


@functools.cache
def _top_level_by_source() -> dict[str, list[Import]]:
    by_source: dict[str, list[Import]] = {}
    for imp in all_imports():
        if imp.top_level:
            by_source.setdefault(imp.source, []).append(imp)
    return by_source


@functools.cache
def _reaches_extra(module: str) -> bool:
    """Whether importing ``module`` imports an optional extra, through top-level imports."""
    for imp in _top_level_by_source().get(module, ()):
        if any(imp.target == x or imp.target.startswith(x + ".") for x in OPTIONAL_EXTRAS):
            return True
        if imp.target.startswith(ROOT + ".") and imp.target != module and is_module(imp.target):
            if _reaches_extra(imp.target):
                return True
    return False


def _optional(target: str) -> bool:
    if any(target == x or target.startswith(x + ".") for x in OPTIONAL_EXTRAS):
        return True
    return target.startswith(ROOT + ".") and is_module(target) and _reaches_extra(target)


def test_function_local_imports_only_for_optional_extras():
    local = [imp for imp in all_imports() if imp.local]
    assert local, "no function-local import seen: the reader is broken"
    hidden = [
        f"{imp.path}:{imp.line}: {imp.target}"
        for imp in local
        if not _optional(imp.target) and not _kept(imp)
    ]
    assert not hidden, "move these imports to the top of their file:\n" + "\n".join(hidden)


def test_an_extra_is_found_through_the_modules_that_import_it():
    assert _optional("twinnav.robots.ros2.config")  # imports cyclonedds at its top
    assert _optional("twinnav.runlog")  # its writer imports mcap
    assert not _optional("twinnav.sim.world")


def _heavy_after(*argv: str) -> list[str]:
    """Which of torch and numba a fresh ``twinnav ARGV`` process has imported when it ends."""
    code = (
        "import sys\n"
        "from twinnav.cli import main\n"
        "try:\n"
        "    main(sys.argv[1:])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print('HEAVY', *[m for m in ('torch', 'numba') if m in sys.modules])\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=240
    ).stdout
    lines = [line.split()[1:] for line in out.splitlines() if line.startswith("HEAVY")]
    assert lines, f"twinnav {' '.join(argv)} printed no HEAVY line:\n{out[-2000:]}"
    return lines[-1]


def test_the_cli_starts_without_torch_and_its_help_without_numba():
    """Imports moved to the top must not make every start heavy (the parser reads the options
    of every command): ``--help`` loads neither, ``scenarios`` (it builds each world) no torch."""
    assert _heavy_after("--help") == []
    assert "torch" not in _heavy_after("scenarios")
