"""Sphinx configuration: the sonarmap documentation site (``sphinx-build -W docs docs/_build``)."""

import sonarmap

project = "sonarmap"
author = "the sonarmap developers"
release = version = sonarmap.__version__
root_doc = "site"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "examples", "auto_examples/*.ipynb", "auto_examples/*.py"]
autosummary_generate = True
autosummary_ignore_module_all = False  # a module's public names are its __all__
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
myst_heading_anchors = 3
suppress_warnings = [
    "myst.xref_missing",  # links to files outside the site (../sonarmap/...)
    "config.cache",  # sphinx_gallery_conf holds the scraper function: rebuilt every time
]


def _figure_scraper(block, block_vars, gallery_conf):  # sphinx-gallery calls it so
    """Save the matplotlib Figures an example holds in its globals (the project draws with the
    object API, not pyplot, so the default scraper would find none)."""
    from matplotlib.figure import Figure
    from sphinx_gallery.scrapers import figure_rst

    seen = block_vars.setdefault("_saved_figures", set())
    paths = []
    for value in list(block_vars["example_globals"].values()):
        if isinstance(value, Figure) and id(value) not in seen:
            seen.add(id(value))
            path = next(block_vars["image_path_iterator"])
            value.savefig(path, dpi=110, bbox_inches="tight")
            paths.append(path)
    return figure_rst(paths, gallery_conf["src_dir"])


sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "image_scrapers": (_figure_scraper,),
}
html_theme = "alabaster"
