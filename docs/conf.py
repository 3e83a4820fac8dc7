"""Sphinx configuration of the fjr_pin documentation.

Build (from the repository root, with the ``docs`` extra installed)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

``-W`` turns every warning into an error: a broken reference, a docstring that does not
parse or a gallery example that fails fails the build.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(ROOT))

import fjr_pin  # noqa: E402

project = "fjr_pin"
author = "the fjr_pin authors"
copyright = "the fjr_pin authors, BSD-3-Clause"  # noqa: A001
version = release = fjr_pin.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.intersphinx",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "fjr_docs",  # docs/_ext/fjr_docs.py: TOML reference, performance tables, quoted figures
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_generated", "Thumbs.db", ".DS_Store", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "auto_examples/*.json",
                    "auto_examples/*.md5", "sg_execution_times.rst"]
suppress_warnings = ["config.cache"]  # sphinx-gallery's callables are not picklable

# -- MyST (Markdown pages) ---------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "substitution"]
myst_heading_anchors = 3
# myst_substitutions (the quoted figures) are filled by fjr_docs from docs/figures.json

# -- API reference ---------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
templates_path = ["_templates"]
autodoc_typehints = "none"  # numpydoc sections carry the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

# numpydoc also parses class docstrings for signatures, where it warns (a Python warning,
# not a Sphinx one) about sections it does not know; fjr_docs moves those sections into
# Notes before the docstring is rendered, so nothing is lost.
warnings.filterwarnings("ignore", message="Unknown section", category=UserWarning)

intersphinx_mapping: dict[str, tuple[str, None]] = {}

# -- Gallery -----------------------------------------------------------------
# Every examples/*.py is executed at build time and its figures are embedded.
# A script whose name matches ``ignore_pattern`` (``_long`` before ``.py``) is kept out
# of the gallery: use it for examples that take more than about 20 s.
sphinx_gallery_conf = {
    "examples_dirs": [str(ROOT / "examples")],
    "gallery_dirs": ["auto_examples"],
    "filename_pattern": r".*\.py",
    "ignore_pattern": r"(__init__|_long)\.py",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
    "show_memory": False,
    "image_scrapers": ("matplotlib",),
}

# -- HTML --------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = "fjr_pin"
html_static_path: list[str] = []
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": [],
}
html_show_sourcelink = False
