"""The README's and the docs' examples run as written, and their links and layout hold.

Every TOML block of the README and of the docs' pages is a problem that designs; every
relative link points at a file of the repository; the architecture page names every module in
the row of its layer package.
"""

import re
from pathlib import Path

import pytest

import qdesign as qd

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
PAGES = {p.name: p.read_text() for p in sorted((ROOT / "docs").glob("*.md"))}
BLOCKS = re.findall(r"```toml\n(.*?)```", README + "".join(PAGES.values()), flags=re.S)


def test_the_docs_have_their_examples():
    tables = "".join(BLOCKS)
    for table in ("[loop]", "[monte_carlo]", "[pod]", "[[measurements]]", "[disturbance]",
                  "[design.socp]"):
        assert table in tables, table


@pytest.mark.parametrize("text", BLOCKS, ids=[re.search(r'name = "(\w+)"', b).group(1)
                                              for b in BLOCKS])
def test_every_toml_block_designs(text):
    p = qd.problem_from_toml_text(text)
    d = qd.design_socp(p, order=12)
    assert d.status == qd.certified.result.OPTIMAL and d.certified


def test_quick_start_is_a_venv_and_two_commands_the_last_the_suite():
    block = README.split("## Quick start", 1)[1].split("```", 2)[1].strip().splitlines()
    assert len(block) == 3
    assert block[0].startswith("python3 -m venv ")
    assert block[1].startswith("python3 -m pip install . && qdesign compare paper")
    assert "pip install" in block[2] and "pytest" in block[2] and "ruff check" in block[2]


def test_the_readme_fits_two_screens_and_gives_the_docs_command():
    assert len(README.splitlines()) <= 90
    block = README.split("## Documentation", 1)[1].split("```", 2)[1].strip().splitlines()
    assert len(block) == 1 and "sphinx -W" in block[0] and '".[docs]"' in block[0]


def _links(text):
    """Relative link targets of a Markdown text (``[x](target)``, ``![x](target)``)."""
    return [t for t in re.findall(r"\]\(([^)\s]+)\)", text)
            if not t.startswith(("http://", "https://", "mailto:"))]


def _broken(base: Path, text: str, anchors: dict) -> list:
    out = []
    for t in _links(text):
        path, _, anchor = t.partition("#")
        target = (base / path).resolve() if path else None
        if target is not None and not target.exists():
            out.append(t)
        elif anchor and (target is None or target.suffix == ".md"):
            page = target.name if target is not None else None
            if anchor not in anchors.get(page, set()):
                out.append(t)
    return out


def _anchors(text: str) -> set:
    """MyST's (and GitHub's) anchors of a page's headings."""
    out, fence = set(), False
    for line in text.splitlines():
        fence ^= line.startswith("```")
        m = None if fence else re.match(r"^#{1,3} (.*)", line)
        if m:
            h = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower())
            out.add(h.replace(" ", "-"))
    return out


def test_every_relative_link_of_the_readme_and_the_docs_resolves():
    anchors = {name: _anchors(text) for name, text in PAGES.items()}
    broken = [f"README.md: {t}" for t in _broken(ROOT, README, {})]
    for name, text in PAGES.items():
        anchors[None] = anchors[name]
        broken += [f"docs/{name}: {t}" for t in _broken(ROOT / "docs", text, anchors)]
    assert not broken, broken


@pytest.mark.parametrize("path", sorted((ROOT / "docs").rglob("*.toml")), ids=lambda p: p.name)
def test_every_problem_file_of_the_docs_loads_with_its_data(path):
    # docs/bench/bench.toml named its sweep from where it stood before the docs moved (a
    # file that did not exist, found when init --from rewrote it): each file loads as shipped
    assert qd.load_problem(path).name == path.stem


def test_the_link_check_finds_a_broken_link(tmp_path):
    (tmp_path / "a.md").write_text("# A\n\n## Here\n")
    text = "[ok](a.md#here) [no file](b.md) [no anchor](a.md#there) [self](#gone)"
    anchors = {"a.md": _anchors((tmp_path / "a.md").read_text()), None: {"a"}}
    assert _broken(tmp_path, text, anchors) == ["b.md", "a.md#there", "#gone"]


def test_the_architecture_page_names_every_module_in_its_layer():
    page = PAGES["architecture.md"]
    rows = {m.group(1): m.group(2) for m in re.finditer(
        r"^\| [^|]+ \| `qdesign/(\w+)(?:/|\.py)` \| (.*) \|$", page, flags=re.M)}
    pkg = ROOT / "qdesign"
    layers = [p.name for p in pkg.iterdir() if (p / "__init__.py").is_file()]
    assert set(rows) == set(layers) | {"cli"}, sorted(rows)
    missing = []
    for layer in layers:
        for f in (pkg / layer).rglob("*.py"):
            rel = f.relative_to(pkg / layer).with_suffix("").as_posix()
            if rel == "__init__" or rel.startswith("_") or "/_" in rel:
                continue
            name = rel.removesuffix("/__init__")
            first = name.split("/")[0]
            if not re.search(rf"`{re.escape(name)}`|`{re.escape(first)}/`|`[\w.]*{first}\b",
                             rows[layer]):
                missing.append(f"{layer}/{name}")
    assert not missing, missing


def _library_block() -> str:
    return PAGES["library.md"].split("```python\n", 1)[1].split("```", 1)[0]


def test_the_library_example_runs_as_written_but_its_compare():
    """The library page's block, line by line as written (its last line, ``qd.compare``, the
    whole harness, runs under -m slow): every name is the public API's."""
    lines = _library_block().splitlines()
    assert lines[-1].startswith("result = qd.compare(problem)")
    ns = {}
    exec("\n".join(lines[:-1]), ns)  # noqa: S102 - the docs' own example
    assert ns["design"].certified and ns["low"].order <= 5
    assert ns["bound"].certified and ns["bound"].lo <= ns["design"].verified_gamma
    assert set(ns["certs"]) >= {"eq35"}


@pytest.mark.slow
def test_the_library_example_runs_as_written():
    ns = {}
    exec(_library_block(), ns)  # noqa: S102 - the docs' own example
    assert ns["result"].rows
