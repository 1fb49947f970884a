"""Sphinx configuration of qdesign's documentation (build: see the README's docs command)."""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))  # the gallery's scripts import their _common
os.environ.setdefault("MPLBACKEND", "Agg")

import qdesign  # noqa: E402

project = "qdesign"
author = "the qdesign developers"
copyright = "2026, the qdesign developers"  # noqa: A001
release = qdesign.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# the outputs of the README's commands (compare, init --from) live beside the pages that show
# them; they are figures and data, not pages
exclude_patterns = ["_build", "paper/*.md", "specs/*.md", "bench/*", "gallery/*.ipynb",
                    "gallery/*.py", "gallery/*.zip", "gallery/*.json", "gallery/*.md5"]
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

autosummary_generate = True
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "experiments"),
    "gallery_dirs": "gallery",
    # the experiments are the gallery: each runs as its own command would, at its config
    "filename_pattern": r"/\d\d_\w+\.py$",
    "ignore_pattern": r"(_common|make_\w+)\.py$",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "plot_gallery": "True",
    "abort_on_example_error": True,
    "min_reported_time": 0,
    "remove_config_comments": True,
    "reset_argv": "_common.gallery_argv",
}

html_theme = "pydata_sphinx_theme"
html_title = f"qdesign {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
}
html_static_path = []
nitpicky = False
