"""The package's import graph (issue #21): no cycle among qdesign's modules, at any depth."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "qdesign"


def _modules() -> dict:
    mods = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = p
    return mods


def _edges(mods) -> dict:
    edges = {m: set() for m in mods}
    for m, p in mods.items():
        pkg = m if p.name == "__init__.py" else m.rsplit(".", 1)[0]
        for n in ast.walk(ast.parse(p.read_text())):
            if isinstance(n, ast.ImportFrom):
                if n.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - n.level + 1]
                    tgt = ".".join(base + ([n.module] if n.module else []))
                else:
                    tgt = n.module or ""
                outs = [tgt] + [f"{tgt}.{a.name}" for a in n.names]
            elif isinstance(n, ast.Import):
                outs = [a.name for a in n.names]
            else:
                continue
            edges[m] |= {o for o in outs if o in mods and o not in (m, "qdesign")}
    return edges


def _cycles(edges) -> list:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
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

    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle():
    mods = _modules()
    assert "qdesign.socp" in mods and "qdesign.sim.sampled" in mods
    assert _cycles(_edges(mods)) == []


def test_the_cycle_finder_finds_a_cycle():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(edges) == [["a", "b", "c"]]


def test_the_problem_layer_does_not_reach_the_simulator():
    """Reading a problem (its modules and all they import, at any depth) never imports
    qdesign.sim: the pod's parameters live in qdesign.podparams, below both."""
    edges = _edges(_modules())
    seen, todo = set(), ["qdesign.problem"]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += sorted(edges[m])
    assert "qdesign.podparams" in seen
    assert not [m for m in seen if m == "qdesign.sim" or m.startswith("qdesign.sim.")]


# The documented places where qdesign imports its own modules inside functions, and why.
LAZY_PLACES = {
    # the door: --help, argument errors and a bad problem file answer before any numerics
    "qdesign/cli.py": None,
    # the problem layer is read by the door with numpy alone (a bad file is refused before
    # python-control loads); it builds its LTI objects with lti/grid/dob/cone/discrete only
    # when asked for them
    "qdesign/problem.py": {"lti", "grid"},
    "qdesign/costs.py": {"lti", "grid", "dob", "cone"},
    "qdesign/result.py": {"lti", "discrete"},
    # solver back ends, imported when chosen (as cvxpy imports its solver interfaces)
    "qdesign/solvers/__init__.py": {None},
    # the pod's numba kernel, compiled only when a pod is simulated
    "qdesign/sim/podsim.py": {None},
}


def test_own_module_imports_inside_functions_only_in_the_documented_places():
    found = []
    for p in sorted(ROOT.rglob("*.py")):
        rel = p.relative_to(ROOT.parent).as_posix()
        tree = ast.parse(p.read_text())
        for fn in (n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef,
                                                                ast.AsyncFunctionDef))):
            for x in ast.walk(fn):
                if not (isinstance(x, ast.ImportFrom) and x.level):
                    continue
                allowed = LAZY_PLACES.get(rel, set())
                if allowed is None or x.module in allowed:
                    continue
                found.append(f"{rel}:{x.lineno} from {'.' * x.level}{x.module or ''}")
    assert not found, found


def test_the_problem_layer_reads_a_file_without_the_numerical_stack():
    """Why the places above are lazy: reading and checking a problem file, the registry's
    keys and the door load none of python-control, cvxpy, scipy, matplotlib or numba."""
    import subprocess
    import sys

    code = ("import sys\nfrom qdesign.problem import check_problem_file\n"
            "from qdesign.costs import hardable_keys\nimport qdesign.cli, qdesign.result\n"
            "check_problem_file('paper'); hardable_keys()\n"
            "print(sorted(m for m in ('control', 'cvxpy', 'scipy', 'matplotlib', 'numba') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
