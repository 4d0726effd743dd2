"""Sphinx configuration of the frfdecouple documentation site (``make docs``).

The API pages are generated from ``frfdecouple.__all__`` and
``frfdecouple.examples.__all__`` at every build (``api/index.rst`` is written
here, the page per name by autosummary), so a new public name appears without
editing any page by hand. The build is offline: no intersphinx, nothing fetched.
"""

from __future__ import annotations

import logging
from pathlib import Path

import frfdecouple
import frfdecouple.examples

HERE = Path(__file__).resolve().parent
# the gallery scripts' output shows results, not the library's progress log
logging.getLogger("frfdecouple").setLevel(logging.WARNING)

project = "frfdecouple"
author = "frfdecouple developers"
copyright = "frfdecouple developers"
version = release = frfdecouple.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_templates", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]

html_theme = "furo"
html_title = f"frfdecouple {release}"
html_static_path: list[str] = []
html_show_sourcelink = False

# -- Markdown pages (MyST): the anchors of docs/method.md's headings, as GitHub makes them --
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

# -- API pages -------------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_typehints = "none"
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# -- gallery: the scripts in examples/gallery/, run at every build -----------------------
sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "examples" / "gallery"),
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "show_memory": False,
    "backreferences_dir": None,
    "reference_url": {},
    "image_scrapers": ("matplotlib",),
    "matplotlib_animations": False,
    "write_computation_times": False,
}

#: Headings of the API index: (module, title, names).
API_GROUPS = [
    ("frfdecouple", "The package frfdecouple",
     [n for n in frfdecouple.__all__ if n not in ("__version__", "examples")]),
    ("frfdecouple.examples", "Bundled examples: frfdecouple.examples",
     list(frfdecouple.examples.__all__)),
]


def _write_api_index() -> None:
    """``api/index.rst``: one autosummary table (and page) per public name."""
    lines = [
        ".. This file is written by docs/conf.py at every build; do not edit it.",
        "",
        "API reference",
        "=============",
        "",
        "Every public name, one page each, generated from ``__all__``. Conventions:",
        "``H[out, in, freq]``, frequencies in Hz, real ``Ty`` ``(n_out, r)`` and",
        "``Tu`` ``(r, n_in)``; the method behind the names is on the",
        ":doc:`method page <../method>`.",
        "",
    ]
    for module, title, names in API_GROUPS:
        lines += [title, "-" * len(title), "", f".. currentmodule:: {module}", "",
                  ".. autosummary::", "   :toctree: generated", "   :nosignatures:", ""]
        lines += [f"   {name}" for name in names]
        lines.append("")
    out = HERE / "api" / "index.rst"
    out.parent.mkdir(exist_ok=True)
    text = "\n".join(lines)
    if not out.is_file() or out.read_text(encoding="utf-8") != text:
        out.write_text(text, encoding="utf-8")


_write_api_index()
