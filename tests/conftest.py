import warnings

import pytest

import qdesign as qd


@pytest.fixture(scope="session")
def paper():
    return qd.load_problem("paper")


@pytest.fixture(scope="session")
def paper_hinf(paper):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return qd.design_hinf(paper)


@pytest.fixture
def write_problem(tmp_path):
    def _write(text, name="p.toml"):
        path = tmp_path / name
        path.write_text(text)
        return path

    return _write
