"""Sphinx configuration of the bouncelab manual.

Build: ``pip install -e ".[docs]"`` and
``sphinx-build -W --keep-going -b html docs docs/_build/html`` (warnings are errors;
``tests/test_docs.py`` runs exactly this).
"""

import os
import shutil
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, ROOT)  # the packages, importable from a clone without installing
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "_ext"))

project = "bouncelab"
author = "the bouncelab authors"
copyright = "the bouncelab authors"  # noqa: A001 - Sphinx's name
release = version = "0.1.0"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "cli_reference",  # docs/_ext/cli_reference.py: the CLI reference from bouncelab.cli's parser
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
templates_path = ["_templates"]
html_theme = "alabaster"  # built into Sphinx: no extra dependency
html_static_path = ["_static"]
html_title = "bouncelab"

# -- MyST: the README's Markdown, with $...$ maths and heading anchors for #links ----------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 4

# -- API reference -----------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# autosummary writes one stub per module into docs/generated/; remove the previous build's
# stubs first, so that a module renamed or split since then leaves no stale page behind.
HERE = os.path.dirname(os.path.abspath(__file__))
shutil.rmtree(os.path.join(HERE, "generated"), ignore_errors=True)
