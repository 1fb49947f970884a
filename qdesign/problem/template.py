"""``qdesign init``: a commented problem-file template that designs as it stands.

The template (``qdesign/problem/files/template.toml``) is a DC motor velocity loop with a PI
controller, every table explained, the optional ones commented out; the tests design it with
every route.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ..core.errors import ProblemError
from ..core.io import check_output_file, write_text

__all__ = ["template_text", "write_template", "check_init_target"]


def template_text() -> str:
    """The template's TOML text."""
    return resources.files("qdesign.problem").joinpath("files", "template.toml").read_text("utf-8")


def write_template(path, *, force: bool = False) -> Path:
    """Write the template to ``path`` (refusing to overwrite unless ``force``).

    Raises
    ------
    ProblemError
        If ``path`` exists (without ``force``) or cannot be written.
    """
    return write_text(check_init_target(path, force=force), template_text())


def check_init_target(path, *, force: bool = False) -> Path:
    """The problem file ``init`` may write: a ``.toml`` path, new unless ``force``, writable.

    Raises
    ------
    ProblemError
        Otherwise (nothing is written).
    """
    path = Path(path)
    if path.suffix != ".toml":
        raise ProblemError(f"{path}: a problem file ends in .toml")
    if path.exists() and not force:
        raise ProblemError(f"{path} exists; pass --force to overwrite it")
    check_output_file(path, "init")
    return path
