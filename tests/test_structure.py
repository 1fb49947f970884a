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
