"""The package's import graph (issue #21): no cycle among qdesign's modules, at any depth."""

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "qdesign"


@functools.lru_cache(maxsize=512)
def _parsed(text: str) -> ast.Module:
    """The syntax tree of a source text, parsed once per worker (the walkers only read it)."""
    return ast.parse(text)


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
        for n in ast.walk(_parsed(p.read_text())):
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


@functools.cache
def _package_edges() -> dict:
    """qdesign's own import graph, made once per worker (the tests only read it)."""
    return _edges(_modules())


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
    assert "qdesign.routes.socp" in mods and "qdesign.sim.sampled" in mods
    assert _cycles(_package_edges()) == []


def test_the_cycle_finder_finds_a_cycle():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(edges) == [["a", "b", "c"]]


def test_the_problem_layer_does_not_reach_the_simulator():
    """Reading a problem (its modules and all they import, at any depth) never imports
    qdesign.sim: the pod's parameters live in qdesign.core.podparams, below both."""
    edges = _package_edges()
    seen, todo = set(), ["qdesign.problem"]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += sorted(edges[m])
    assert "qdesign.core.podparams" in seen
    assert not [m for m in seen if m == "qdesign.sim" or m.startswith("qdesign.sim.")]


# The one documented place where qdesign imports its own modules inside functions: the
# command line's door. Everything below the door imports numpy at its top, and the door sets
# the BLAS thread variables before numpy reads them (qdesign.core.threads.limit_by_environment) and
# answers --help and argument errors without it. The package's namespace (qdesign/__init__)
# is the door's other half: its names are resolved on first use (PEP 562), because the
# console script imports the package before qdesign.cli.
LAZY_PLACE = "qdesign/cli.py"
# qdesign's heavy third-party packages: imported by qdesign.core.heavy only, on first use
HEAVY = ("control", "scipy", "cvxpy", "clarabel", "slycot", "matplotlib", "numba", "flint",
         "joblib", "dask")


def _function_imports(root=ROOT):
    """(file, line, module, own) of every import statement inside a function body."""
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root.parent).as_posix()
        tree = _parsed(p.read_text())
        for fn in (n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef,
                                                                ast.AsyncFunctionDef))):
            for x in ast.walk(fn):
                if isinstance(x, ast.ImportFrom):
                    yield rel, x.lineno, "." * x.level + (x.module or ""), bool(x.level)
                elif isinstance(x, ast.Import):
                    for a in x.names:
                        yield rel, x.lineno, a.name, False


def _misplaced_function_imports(root=ROOT) -> list:
    return [f"{rel}:{line} {mod}" for rel, line, mod, own in _function_imports(root)
            if not (rel == LAZY_PLACE and own)]


def test_imports_inside_functions_only_at_the_door():
    """No import statement inside a function anywhere, but the CLI's imports of qdesign's
    own command modules."""
    found = _misplaced_function_imports()
    assert not found, found


def _heavy_imports(root=ROOT) -> list:
    found = []
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root.parent).as_posix()
        if rel == "qdesign/core/heavy.py":
            continue
        for x in ast.walk(_parsed(p.read_text())):
            names = ([a.name for a in x.names] if isinstance(x, ast.Import) else
                     [x.module] if isinstance(x, ast.ImportFrom) and not x.level else [])
            found += [f"{rel}:{x.lineno} {n}" for n in names
                      if n and n.split(".")[0] in HEAVY]
    return found


def test_heavy_packages_are_imported_only_by_qdesign_heavy():
    found = _heavy_imports()
    assert not found, found


def test_the_walkers_find_what_they_forbid(tmp_path):
    """Both walkers fail on a package of their own holding each forbidden import."""
    pkg = tmp_path / "qdesign"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "ok.py").write_text("import os\nfrom .heavy import ct\n\ndef f():\n    return os\n")
    (pkg / "sub" / "bad.py").write_text("import scipy.linalg as sla\n\ndef f():\n"
                                        "    import json\n    from ..lti import freqresp\n")
    (pkg / "cli.py").write_text("def main():\n    from .problem import load_problem\n"
                                "    import control\n")
    assert _misplaced_function_imports(pkg) == ["qdesign/cli.py:3 control",
                                                "qdesign/sub/bad.py:4 json",
                                                "qdesign/sub/bad.py:5 ..lti"]
    assert _heavy_imports(pkg) == ["qdesign/cli.py:3 control",
                                   "qdesign/sub/bad.py:1 scipy.linalg"]


def _loaded_after(code: str, watch=HEAVY + ("numpy",)) -> list:
    """The packages of ``watch`` loaded after running ``code`` in a fresh interpreter."""
    import subprocess
    import sys

    probe = f"import sys\n{code}\nprint(sorted(m for m in {tuple(watch)!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout
    return eval(out.strip())  # noqa: S307 - a list of names printed by the probe


def test_the_probe_sees_a_loaded_package():
    assert _loaded_after("import numpy") == ["numpy"]
    # a deferred module loads on its first attribute, and nothing else heavy with it
    assert _loaded_after("from qdesign.core.heavy import sla\nsla.norm",
                         ["scipy", "control", "cvxpy"]) == ["scipy"]


def test_the_door_and_the_problem_layer_load_no_numerical_stack():
    """Why the door is lazy: the CLI module, the package, reading and checking a problem
    file and the registry's keys load neither numpy nor any heavy package."""
    code = ("import qdesign, qdesign.cli\nfrom qdesign.problem import check_problem_file\n"
            "from qdesign.problem.costs import hardable_keys\nimport qdesign.certified.result\n"
            "check_problem_file('paper'); hardable_keys()")
    loaded = _loaded_after(code)
    assert loaded == ["numpy"]  # the problem layer is numpy's (its checks need arrays)
    assert _loaded_after("import qdesign, qdesign.cli") == []


def test_the_door_answers_help_and_a_bad_file_with_numpy_alone(tmp_path):
    """``qdesign --help`` and a refused problem file load none of the heavy packages, and the
    BLAS thread variables are set before numpy loads (qdesign.core.threads.limit_by_environment)."""
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    for argv in (["--help"], ["design", str(bad)]):
        code = ("import os, sys\nfor v in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', "
                "'QDESIGN_BLAS_THREADS'):\n    os.environ.pop(v, None)\n"
                "import builtins\nseen = {}\nreal = builtins.__import__\n"
                "def hook(name, *a, **k):\n"
                "    if name == 'numpy' and 'numpy' not in sys.modules:\n"
                "        seen['env'] = os.environ.get('OPENBLAS_NUM_THREADS')\n"
                "    return real(name, *a, **k)\nbuiltins.__import__ = hook\n"
                "from qdesign.cli import main\n"
                "try:\n    main(" + repr(argv) + ")\nexcept SystemExit as e:\n"
                "    assert e.code in (0, 2), e.code\n"
                "print('ENV', seen.get('env'), file=sys.stderr)")
        import subprocess
        import sys

        probe = f"{code}\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))"
        r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr[-500:]
        assert r.stdout.strip().splitlines()[-1] == "[]", (argv, r.stdout[-300:])
        assert "ENV 1" in r.stderr, (argv, r.stderr[-300:])


def test_importing_every_module_loads_no_heavy_package_until_used():
    """Every module of qdesign imports with none of the heavy packages loaded; numba (which
    brings scipy) loads with the simulator, whose functions are compiled where they are
    defined (qdesign.sim.jit), and only there."""
    mods = sorted(m for m in _modules() if m != "qdesign")
    code = "import importlib\n" + "".join(f"importlib.import_module({m!r})\n" for m in mods)
    assert set(_loaded_after(code, HEAVY)) == {"numba", "scipy"}
    reach = _reaches_sim()
    below = [m for m in mods if m not in reach]
    assert "qdesign.problem" in below and "qdesign.core.lti" in below
    code = "import importlib\n" + "".join(f"importlib.import_module({m!r})\n" for m in below)
    assert _loaded_after(code, HEAVY) == []


def _reaches_sim() -> set:
    """The modules that import qdesign.sim, at any depth (importing a module runs its
    packages' ``__init__`` first: those count too)."""
    edges = _package_edges()
    out = set()
    for m in edges:
        seen, todo = set(), [m]
        while todo:
            x = todo.pop()
            if x not in seen:
                seen.add(x)
                parents = [".".join(x.split(".")[:k]) for k in range(2, x.count(".") + 1)]
                todo += sorted(edges[x]) + parents
        if any(x == "qdesign.sim" or x.startswith("qdesign.sim.") for x in seen):
            out.add(m)
    return out


# The layers are qdesign's subpackages, in the import order the package's docstring lists
# them (qdesign/__init__.py): a module imports only from its own layer and the ones before it.
# The layer of a module is the first package of its path; the package's own __init__ and
# _version sit with the foundations, the door (cli) on top.
TOP_LEVEL = {"qdesign", "qdesign._version", "qdesign.cli"}


def _layer_order() -> list:
    import re

    doc = ast.get_docstring(ast.parse((ROOT / "__init__.py").read_text()))
    return list(dict.fromkeys(re.findall(r"^``qdesign\.(\w+)``$", doc, flags=re.M)))


def _layer(module: str) -> int:
    order = _layer_order()
    if module in ("qdesign", "qdesign._version"):
        return order.index("core")
    return order.index(module.split(".")[1])


def test_every_module_lives_in_a_layer_package():
    order = _layer_order()
    assert order[0] == "core" and order[-1] == "cli" and len(order) == 8, order
    packages = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()}
    assert packages == set(order) - {"cli"}, packages
    loose = sorted(m for m in _modules() if m.count(".") == 1 and m not in TOP_LEVEL
                   and m.split(".")[1] not in packages)
    assert not loose, loose


def test_every_import_goes_down_the_layers():
    order = _layer_order()
    edges = _package_edges()
    up = [f"{m} ({order[_layer(m)]}) imports {x} ({order[_layer(x)]})"
          for m in sorted(edges) for x in sorted(edges[m]) if _layer(x) > _layer(m)]
    assert not up, up


def test_the_layer_check_finds_an_import_up_the_layers(tmp_path):
    """The edge walker sees a core module importing a route, which the layer order forbids."""
    pkg = tmp_path / "qdesign"
    for sub in ("core", "routes"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "core" / "lti.py").write_text("from ..routes.socp import design_socp\n")
    (pkg / "routes" / "socp.py").write_text("from ..core.lti import x\n")
    mods = {}
    for p in pkg.rglob("*.py"):
        parts = p.relative_to(tmp_path).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    edges = _edges(mods)
    assert edges["qdesign.core.lti"] == {"qdesign.routes.socp"}
    assert _layer("qdesign.routes.socp") > _layer("qdesign.core.lti")


def test_old_import_paths_are_the_modules_themselves():
    """A module's path before the layers were packages gives the same module object."""
    import importlib

    import qdesign

    for old, new in [("qdesign.socp", "qdesign.routes.socp"),
                     ("qdesign.costs", "qdesign.problem.costs"),
                     ("qdesign.basis.kautz", "qdesign.routes.basis.kautz"),
                     ("qdesign.sim.runs", "qdesign.harness.runs")]:
        assert importlib.import_module(old) is importlib.import_module(new)
        assert importlib.import_module(new).__spec__.name == new
    from qdesign.lti import freqresp  # noqa: F401 - the old form of an import
    assert qdesign.lti is importlib.import_module("qdesign.core.lti")
    assert set(qdesign.MOVED.values()) <= set(_modules())
