"""The source's shape: imports run one way (no cycle between the modules of src/spikearm, imports
inside functions included) and functions stay small (≤ 60 lines; ≤ 12 parameters outside the CLI)."""

import ast
from collections import deque
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "spikearm"
MAX_LINES = 60
"""Longest function, def line to last line."""
MAX_PARAMETERS = 12
"""Most parameters of a function outside the CLI (self and cls not counted)."""
CLI = "spikearm.cli"


def modules(package: Path = PACKAGE) -> dict:
    """Module name → (path, syntax tree) of every module under `package` (a package is its __init__)."""
    found = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        found[name] = (path, ast.parse(path.read_text(), str(path)))
    return found


def imported(name: str, path: Path, tree: ast.AST, known) -> set:
    """The modules of `known` that module `name` imports anywhere in its code, relative imports resolved;
    `from p import x` imports p and, when it is a module, p.x."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[:len(package.split(".")) - node.level + 1] if node.level else []
            source = ".".join(base + ([node.module] if node.module else []))
            targets.add(source)
            targets.update(f"{source}.{alias.name}" for alias in node.names)
    return {t for t in targets if t in known and t != name}


def import_graph(found: dict) -> dict:
    """Module → the set of modules it imports."""
    return {name: imported(name, path, tree, found) for name, (path, tree) in found.items()}


def strongly_connected(graph: dict) -> list:
    """The strongly connected sets of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, sets = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            members = []
            while not members or members[-1] != v:
                members.append(stack.pop())
                on_stack.discard(members[-1])
            if len(members) > 1:
                sets.append(sorted(members))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sets


def cycle_in(graph: dict, members: list) -> list:
    """One shortest cycle through the first of `members` (a strongly connected set), as modules in order."""
    start, inside = members[0], set(members)
    came_from, queue = {}, deque([start])
    while queue:
        v = queue.popleft()
        for w in sorted(graph[v] & inside):
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(came_from[path[-1]])
                return [start, *reversed(path[:-1]), start]
            if w not in came_from:
                came_from[w] = v
                queue.append(w)
    raise AssertionError(f"{members} is not strongly connected")


def import_cycles(graph: dict) -> list:
    """Every import cycle of `graph`, one per strongly connected set: "a → b → a (all in it: a, b, …)"."""
    return [f"{' → '.join(cycle_in(graph, members))} (all in it: {', '.join(members)})"
            for members in strongly_connected(graph)]


def functions(found: dict):
    """(module, function name, def line, lines, parameters without self/cls) of every function."""
    for name, (_, tree) in found.items():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                params = [*a.posonlyargs, *a.args, *a.kwonlyargs, *filter(None, (a.vararg, a.kwarg))]
                if (a.posonlyargs or a.args) and (a.posonlyargs or a.args)[0].arg in ("self", "cls"):
                    params = params[1:]
                yield name, node.name, node.lineno, node.end_lineno - node.lineno + 1, len(params)


def test_no_module_of_spikearm_imports_itself_through_others():
    cycles = import_cycles(import_graph(modules()))
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_walker_finds_a_cycle_through_a_relative_import_inside_a_function(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "top.py").write_text("from .sub.low import f\n")
    (pkg / "sub" / "low.py").write_text("def f():\n    from .. import top\n    return top\n")
    (pkg / "side.py").write_text("import pkg.top\n")
    graph = import_graph(modules(pkg))
    assert graph["pkg.side"] == {"pkg.top"}
    assert import_cycles(graph) == ["pkg.sub.low → pkg.top → pkg.sub.low (all in it: pkg.sub.low, pkg.top)"]


def test_no_function_is_longer_than_60_lines():
    long = [f"{m}.{f} (line {line}): {n} lines" for m, f, line, n, _ in functions(modules()) if n > MAX_LINES]
    assert not long, f"functions over {MAX_LINES} lines:\n" + "\n".join(long)


def test_no_function_outside_the_cli_takes_more_than_12_parameters():
    many = [f"{m}.{f} (line {line}): {k} parameters" for m, f, line, _, k in functions(modules())
            if k > MAX_PARAMETERS and m != CLI and not m.startswith(CLI + ".")]
    assert not many, f"functions with over {MAX_PARAMETERS} parameters:\n" + "\n".join(many)
