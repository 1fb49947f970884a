"""The README's examples run as written: every TOML block is a problem that designs."""

import re
from pathlib import Path

import pytest

import qdesign as qd

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
BLOCKS = re.findall(r"```toml\n(.*?)```", README, flags=re.S)


def test_the_readme_has_its_examples():
    tables = "".join(BLOCKS)
    for table in ("[loop]", "[monte_carlo]", "[pod]", "[[measurements]]", "[disturbance]",
                  "[design.socp]"):
        assert table in tables, table


@pytest.mark.parametrize("text", BLOCKS, ids=[re.search(r'name = "(\w+)"', b).group(1)
                                              for b in BLOCKS])
def test_every_toml_block_designs(text):
    p = qd.problem_from_toml_text(text)
    d = qd.design_socp(p, order=12)
    assert d.status == qd.result.OPTIMAL and d.certified


def test_quick_start_is_a_venv_and_two_commands_the_last_the_suite():
    block = README.split("## Quick start", 1)[1].split("```", 2)[1].strip().splitlines()
    assert len(block) == 3
    assert block[0].startswith("python3 -m venv ")
    assert block[1].startswith("python3 -m pip install . && qdesign compare paper")
    assert "pip install" in block[2] and "pytest" in block[2] and "ruff check" in block[2]
