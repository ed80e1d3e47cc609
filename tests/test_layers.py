"""The package's layers, read from its source: who imports whom (at module level and inside
functions alike), so that a shortcut across a layer fails here, not in a user's install."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "rvas_gym"


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports() -> dict[str, list[tuple[str, tuple[str, ...]]]]:
    """``{module: [(imported module, names taken from it), ...]}`` for every module of the package
    (relative imports resolved); ``from a import b`` where ``a.b`` is a module counts as ``a.b``."""
    modules = {_module_name(p): p for p in PKG.rglob("*.py")}
    out = {}
    for name, path in modules.items():
        edges = []
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        tree = ast.parse(path.read_text(), str(path))
        typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                       and getattr(block.test, "id", getattr(block.test, "attr", None)) == "TYPE_CHECKING"
                       for n in ast.walk(block)}
        for node in ast.walk(tree):
            if id(node) in typing_only:  # annotations only: no import at run time
                continue
            if isinstance(node, ast.Import):
                edges += [(a.name, ()) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    if sub in modules or (PKG.parent / Path(*sub.split("."))).with_suffix(".c").exists():
                        edges.append((sub, ()))
                    else:
                        edges.append((base, (a.name,)))
        out[name] = edges
    return out


IMPORTS = _imports()


def _under(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _edges(src_prefix: str, dst_prefix: str) -> list[str]:
    return sorted({f"{m} -> {d}" for m, es in IMPORTS.items() if _under(m, src_prefix)
                   for d, _ in es if _under(d, dst_prefix)})


EXPERIMENTS = "rvas_gym.experiments"
SERVICES = {f"{EXPERIMENTS}.{s}" for s in ("seeds", "harness", "drives")}
COMMANDS = {m for m in IMPORTS if _under(m, EXPERIMENTS) and m != EXPERIMENTS} - SERVICES
# a command runs another's job whole: the only edges between commands, one way
COMMAND_EDGES = {(f"{EXPERIMENTS}.study", f"{EXPERIMENTS}.training"),
                 (f"{EXPERIMENTS}.benchmark", f"{EXPERIMENTS}.training"),
                 (f"{EXPERIMENTS}.benchmark", f"{EXPERIMENTS}.soak"),
                 (f"{EXPERIMENTS}.recordings", f"{EXPERIMENTS}.paper")}


def test_the_module_list_is_read():
    # the graph below is only as good as its reading: the package's main modules are in it
    for m in ("rvas_gym.envs.rvas_env", "rvas_gym.estimation.batch", f"{EXPERIMENTS}.training"):
        assert m in IMPORTS
    assert any(d == "rvas_gym.sim.world" for d, _ in IMPORTS["rvas_gym.envs.rvas_env"])


def test_nothing_below_the_commands_imports_them():
    outside = [f"{m} -> {d}" for m, es in IMPORTS.items() if not _under(m, EXPERIMENTS)
               for d, _ in es if _under(d, EXPERIMENTS)]
    assert outside == []


def test_the_services_import_no_command():
    bad = [f"{m} -> {d}" for m in SERVICES for d, _ in IMPORTS[m] if d in COMMANDS]
    assert bad == []


def test_commands_import_each_other_only_to_run_a_job_whole():
    between = {(m, d) for m in COMMANDS for d, _ in IMPORTS[m] if d in COMMANDS and d != m}
    assert between <= COMMAND_EDGES, sorted(between - COMMAND_EDGES)


@pytest.mark.parametrize("layer", ["rvas_gym.estimation", "rvas_gym.models", "rvas_gym.sensors", "rvas_gym.state",
                                   "rvas_gym.vehicle"])
def test_the_estimator_and_the_laws_know_no_simulator(layer):
    # the estimator takes arrays (it also runs on a real robot's logs): no PyBullet, no sim
    assert _edges(layer, "pybullet") + _edges(layer, "rvas_gym.sim") + _edges(layer, "pybullet_utils") == []


@pytest.mark.parametrize("layer", ["rvas_gym.sim", "rvas_gym.estimation", "rvas_gym.models", "rvas_gym.sensors",
                                   "rvas_gym.state", "rvas_gym.vehicle", "rvas_gym.allocation"])
def test_nothing_below_the_envs_knows_gymnasium(layer):
    assert _edges(layer, "gymnasium") + _edges(layer, "rvas_gym.envs") == []


def test_no_private_name_is_imported_across_modules():
    # a compiled extension module (``_kernel``, ``_estimator``) is imported by its package's modules
    bad = [f"{m}: from {d} import {n}" for m, es in IMPORTS.items() for d, names in es for n in names
           if n.startswith("_") and not n.startswith("__") and _under(d, "rvas_gym")]
    assert bad == []


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_two_modules_import_each_other_even_inside_a_function():
    # a cycle broken by an import inside a function is still a cycle (pipeline and ukf were one)
    graph = {m: {d for d, _ in es if d in IMPORTS and d != m} for m, es in IMPORTS.items()}
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]  # the check sees one
    assert _cycles(graph) == []


def test_only_the_factory_knows_every_estimation_method():
    methods = {"rvas_gym.estimation.pipeline", "rvas_gym.estimation.ukf", "rvas_gym.estimation.batch"}
    assert [d for d, _ in IMPORTS["rvas_gym.estimation.config"] if d in methods] == []
    ukf_users = {m for m, es in IMPORTS.items() for d, _ in es if d == "rvas_gym.estimation.ukf"}
    assert ukf_users == {"rvas_gym.estimation.factory"}


def test_one_table_of_tasks():
    # ``TASKS`` names the tasks once, in envs/tasks.py; a command's list of ids has its own name
    defines = sorted(m for m, p in ((_module_name(p), p) for p in PKG.rglob("*.py"))
                     if any(isinstance(n, (ast.Assign, ast.AnnAssign)) and "TASKS" in
                            [t.id for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
                             if isinstance(t, ast.Name)]
                            for n in ast.parse(p.read_text()).body))
    assert defines == ["rvas_gym.envs.tasks"]
