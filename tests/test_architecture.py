"""The house rules a reviewer can check: one direction of imports, no import loops, no
``sys.path`` edits and no imports by string, ``sb3_tabq`` free of the aircraft."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("sb3_tabq", "envs", "experiments", "benchmarks", "tuning")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


MODULES = _modules()


def _absolute_module(node: ast.ImportFrom, path: Path) -> str:
    """The absolute name of ``from <node.module> import ...`` in the file ``path``
    (``from .task import x`` in ``envs/pid.py`` is ``envs.task``)."""
    if node.level == 0:
        return node.module or ""
    package = _module_name(path).split(".")
    if path.name != "__init__.py":
        package.pop()
    base = package[:len(package) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(path: Path) -> set[str]:
    """First-party modules a file imports anywhere (function-level and relative imports
    included)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            # ``from a.b import c``: the module a.b.c if it is one, else a.b
            module = _absolute_module(node, path)
            names = [f"{module}.{a.name}" if f"{module}.{a.name}" in MODULES
                     else module for a in node.names]
        else:
            continue
        found.update(n for n in names if n in MODULES)
    return found


GRAPH = {name: _imports(path) - {name} for name, path in MODULES.items()}


def _cycle() -> list[str] | None:
    """One import cycle of :data:`GRAPH`, or None (depth-first)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(GRAPH[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(GRAPH):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_the_scan_sees_the_packages():
    assert {"sb3_tabq.tabular_q", "envs.pid", "experiments.formulations",
            "benchmarks.training", "tuning.objective"} <= set(MODULES)
    assert "envs.pid" in GRAPH["tuning.optimize"]  # function-level imports count too
    assert {"envs.task", "envs.trim"} <= GRAPH["envs.evaluation"]  # relative, in a function
    assert "envs.vec_env" in GRAPH["envs"]  # relative, in a package's __init__


def test_no_import_loops():
    loop = _cycle()
    assert loop is None, f"import loop: {' -> '.join(loop or [])}"


@pytest.mark.parametrize(("package", "forbidden"), [
    ("sb3_tabq", ("envs", "experiments", "benchmarks", "tuning")),
    ("envs", ("sb3_tabq", "experiments", "benchmarks", "tuning")),
    ("experiments", ("benchmarks", "tuning")),
    ("tuning", ("benchmarks",)),
])
def test_imports_point_one_way(package, forbidden):
    bad = sorted(f"{m} -> {dep}" for m, deps in GRAPH.items()
                 if m.split(".")[0] == package for dep in deps
                 if dep.split(".")[0] in forbidden)
    assert not bad, f"{package} must not import {forbidden}: {bad}"


#: The imports by name a module may make, and why: rl-zoo3's ``--gym-packages`` option is a
#: list of modules the user names so that they register their envs;
#: ``benchmarks.tables`` finds the study modules that declare generated tables by walking
#: the study folders, so that it names none of them.
STRING_IMPORTS_ALLOWED = {"sb3_tabq.zoo: importlib.import_module": 1,
                          "benchmarks.tables: importlib.import_module": 1}


def test_no_sys_path_edits_and_no_string_imports():
    bad = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Attribute) and node.attr == "path" and \
                    isinstance(node.value, ast.Name) and node.value.id == "sys":
                bad.append(f"{name}: sys.path")
            if isinstance(node, ast.Attribute) and node.attr == "import_module":
                bad.append(f"{name}: importlib.import_module")
            if isinstance(node, ast.Name) and node.id == "__import__":
                bad.append(f"{name}: __import__")
    for allowed, count in STRING_IMPORTS_ALLOWED.items():
        assert bad.count(allowed) <= count, f"{allowed}: more than {count}"
    bad = [b for b in bad if b not in STRING_IMPORTS_ALLOWED]
    assert not bad, bad


def test_no_study_folder_shadows_a_package():
    """``python benchmarks/x.py`` puts ``benchmarks/`` first on the path: a study folder named
    like a top-level package would hide that package from the script."""
    rooms = {p.name for p in (REPO / "benchmarks").iterdir() if (p / "__init__.py").exists()}
    assert rooms, "no study folders found"
    assert not rooms & set(PACKAGES), rooms & set(PACKAGES)
    assert not {p.stem for p in (REPO / "benchmarks").glob("*/*.py")} & set(PACKAGES)


def test_envs_imports_itself_relatively():
    """The wheel installs ``envs/`` as ``sb3_tabq_envs`` (no generic top-level name), so
    inside the package a module names its siblings relatively, never as ``envs.x``."""
    bad = []
    for name, path in MODULES.items():
        if name.split(".")[0] != "envs":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                bad += [f"{name}: import {a.name}" for a in node.names
                        if a.name.split(".")[0] == "envs"]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and \
                    node.module.split(".")[0] == "envs":
                bad.append(f"{name}: from {node.module}")
    assert not bad, bad


def test_one_function_shapes_a_controller_for_flight():
    """Wrapping a controller in ``HeldFilteredPolicy(..., **flight)`` is done once, by
    ``envs.flight_policy.flown_with``; everything else asks it."""
    wrappers = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        for func in ast.walk(tree):
            if not isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for call in ast.walk(func):
                if isinstance(call, ast.Call) and \
                        getattr(call.func, "id", getattr(call.func, "attr", None)) == \
                        "HeldFilteredPolicy" and any(k.arg is None for k in call.keywords):
                    wrappers.append(f"{name}.{func.name}")
    assert wrappers == ["envs.flight_policy.flown_with"], wrappers


def test_one_module_writes_files_atomically():
    """Temp file and rename live in ``sb3_tabq.persistence`` (``atomic_open``,
    ``atomic_write_text``, ``atomic_write_bytes``), used by every package: no module renames
    a file over another itself."""
    renames = sorted({name for name, path in MODULES.items()
                      for node in ast.walk(ast.parse(path.read_text(), str(path)))
                      if isinstance(node, ast.Attribute) and node.attr in ("replace", "rename")
                      and isinstance(node.value, ast.Name) and node.value.id == "os"
                      or isinstance(node, ast.ImportFrom) and node.module == "os"
                      and any(a.name in ("replace", "rename") for a in node.names)})
    assert renames == ["sb3_tabq.persistence"], renames


def test_one_module_asks_whether_a_process_runs():
    """``sb3_tabq.processes.process_alive`` answers for the stale temp files of a save and
    the trials of a dead tuning worker alike: no other module signals a pid."""
    askers = sorted({name for name, path in MODULES.items()
                     for node in ast.walk(ast.parse(path.read_text(), str(path)))
                     if isinstance(node, ast.Attribute) and node.attr == "kill"
                     and isinstance(node.value, ast.Name) and node.value.id == "os"})
    assert askers == ["sb3_tabq.processes"], askers


def _is_study_module(name: str) -> bool:
    """``benchmarks.<study>.<module>``: a module of a study folder."""
    return name.startswith("benchmarks.") and name.count(".") == 2


def test_studies_register_their_own_tables():
    """A study declares its generated tables (``TABLES = [TableSpec(...)]`` beside its
    renderers); ``benchmarks/tables.py`` finds them without naming a study, and no study
    points up at the command: it refreshes its pages through ``benchmarks.table_registry``."""
    assert not {m for m in GRAPH["benchmarks.tables"] if _is_study_module(m)}, \
        GRAPH["benchmarks.tables"]
    importers = sorted(m for m, deps in GRAPH.items() if "benchmarks.tables" in deps)
    assert not importers, f"modules import benchmarks.tables: {importers}"
    declaring, building = set(), set()
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        if any(isinstance(node, ast.Assign) and
               any(getattr(t, "id", None) == "TABLES" for t in node.targets)
               for node in tree.body):
            declaring.add(name)
        if any(isinstance(node, ast.Call) and getattr(node.func, "id", None) == "TableSpec"
               for node in ast.walk(tree)):
            building.add(name)
    assert len(declaring) >= 8, declaring  # the scan sees the studies
    assert all(_is_study_module(m) for m in declaring), sorted(declaring)
    assert building <= declaring, sorted(building - declaring)


#: what a callback that flies controllers itself would call
_FLYING = {"evaluate", "rollout", "batch_metrics", "evaluation_score", "score_controller"}


def _calls_flying(call: ast.Call) -> bool:
    """``evaluate(...)``, ``evaluation.rollout(...)``...; a callback's own ``self.evaluate()``
    is not flying."""
    func = call.func
    if isinstance(func, ast.Name):
        return func.id in _FLYING
    return isinstance(func, ast.Attribute) and func.attr in _FLYING and \
        not (isinstance(func.value, ast.Name) and func.value.id == "self")


def _callback_classes(package: str) -> dict[str, ast.ClassDef]:
    """The SB3 callbacks (classes deriving from ``BaseCallback``) of a package."""
    return {f"{name}.{node.name}": node for name, path in MODULES.items()
            if name.split(".")[0] == package
            for node in ast.walk(ast.parse(path.read_text(), str(path)))
            if isinstance(node, ast.ClassDef)
            and any(getattr(b, "id", getattr(b, "attr", None)) == "BaseCallback"
                    for b in node.bases)}


def test_one_periodic_evaluation_callback():
    """Evaluation during training is scheduled, timed apart and kept as a curve once, by
    ``benchmarks.periodic_evaluation.PeriodicEvaluation``; what is flown is its probe's
    business, so no benchmark callback flies a controller or keeps a curve itself.
    (``tuning`` cannot import the benchmarks: its pruning ``ScoreCallback`` is its own.)"""
    callbacks = _callback_classes("benchmarks")
    assert "benchmarks.periodic_evaluation.PeriodicEvaluation" in callbacks, sorted(callbacks)
    flying = sorted(name for name, cls in callbacks.items() for node in ast.walk(cls)
                    if isinstance(node, ast.Call) and _calls_flying(node))
    assert not flying, f"callbacks that fly controllers themselves: {flying}"
    curves = sorted({name for name, cls in callbacks.items() for node in ast.walk(cls)
                     if isinstance(node, ast.Attribute) and node.attr == "history"
                     and isinstance(node.value, ast.Name) and node.value.id == "self"
                     and isinstance(node.ctx, ast.Store)})
    assert curves == ["benchmarks.periodic_evaluation.PeriodicEvaluation"], curves


def test_one_rule_names_the_observation_columns():
    """Which columns the observation has, in which order, is decided by
    ``TaskConfig.observed_fields`` alone: the task, the SAC scaling and the table axes ask
    it, so no other module reads the observe_* switches of a configuration."""
    switches = {"observe_error_integral", "observe_previous_action"}
    readers = sorted({name for name, path in MODULES.items()
                      for node in ast.walk(ast.parse(path.read_text(), str(path)))
                      if isinstance(node, ast.Attribute) and node.attr in switches
                      and isinstance(node.ctx, ast.Load)})
    assert readers == ["envs.task_config"], readers


def test_one_rule_gives_a_controller_its_trim():
    """The trim elevator a controller is given (the flown condition's, or the design
    point's with ``trim_reference="design"``) is decided by ``envs.task.given_trim_delta_e_rad``
    alone: the task and the evaluation sets ask it, and only the configuration's validation
    reads the switch besides."""
    readers = sorted({name for name, path in MODULES.items()
                      for node in ast.walk(ast.parse(path.read_text(), str(path)))
                      if isinstance(node, ast.Attribute) and node.attr == "trim_reference"
                      and isinstance(node.ctx, ast.Load)})
    assert readers == ["envs.task", "envs.task_config"], readers


def test_faa_settings_are_fields_of_one_config():
    """An FAA setting is a field of ``sb3_tabq.policies.FAAConfig``: no module threads an
    ``faa_*`` keyword through the layers (a parameter or a keyword argument anywhere; a key
    in the layers that carry ``TabularQ`` keywords), and only ``sb3_tabq.policies`` names
    the keywords of earlier versions (to fold them)."""
    spelled = sorted({f"{name}: {word}" for name, path in MODULES.items()
                      for node in ast.walk(ast.parse(path.read_text(), str(path)))
                      for word in _faa_keywords(node, name.split(".")[0])})
    assert spelled == ["sb3_tabq.policies: faa_sigma_scale",
                       "sb3_tabq.policies: faa_window"], spelled


def _faa_keywords(node: ast.AST, package: str) -> list[str]:
    """The ``faa_*`` names ``node`` receives or passes as a keyword, or (outside the
    studies, whose result keys may start with ``faa_``) writes as a string."""
    if isinstance(node, ast.arg):
        words = [node.arg]
    elif isinstance(node, ast.keyword):
        words = [node.arg or ""]
    elif isinstance(node, ast.Constant) and isinstance(node.value, str) \
            and package != "benchmarks":
        words = [node.value]
    else:
        return []
    return [w for w in words if re.fullmatch(r"faa_[a-z_]+", w) and w != "faa_policy"]
