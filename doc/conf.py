"""Sphinx configuration of the auv_etc documentation.

Built two ways, with the same result:

- ``make docs``: ``sphinx-build -W -n doc doc/_build/html`` in the project's venv (warnings are
  errors, every cross-reference must resolve);
- rosdoc2, as docs.ros.org builds a ROS 2 package (``rosdoc2.yaml`` names this folder as the
  Sphinx source). rosdoc2 copies the folder elsewhere and *execs* this file from a wrapping
  conf.py, so nothing here may rely on ``__file__``; it keeps only the extensions on its
  allowlist (every extension below is on it) and puts the package's folder on ``sys.path``.

The reference pages that must not drift from the code (the command line, the scenario keys,
the nodes) are written by the modules of ``_tools/`` into ``_generated/`` when the builder
starts (:func:`setup`), from the code itself.
"""
import os
import sys

project = 'auv_etc'
author = 'auv_etc maintainers'
copyright = 'auv_etc maintainers. License: Apache-2.0'
release = '0.1.0'
version = '0.1'

extensions = [
    'sphinx.ext.autodoc',
    'sphinx.ext.autosummary',
    'sphinx.ext.napoleon',
    'sphinx.ext.mathjax',
    'sphinx.ext.viewcode',
    'sphinx.ext.graphviz',
    'myst_parser',
]

source_suffix = {'.rst': 'restructuredtext', '.md': 'markdown'}
master_doc = 'index'
exclude_patterns = ['_build', '_generated', '_tools', 'examples', 'Thumbs.db', '.DS_Store']
templates_path = []

# MyST: $...$ and $$...$$ maths (rendered by mathjax), ::: fences, definition lists, and
# anchors for the headings down to ### so that [text](page.md#a-heading) links resolve.
myst_enable_extensions = ['dollarmath', 'amsmath', 'colon_fence', 'deflist']
myst_heading_anchors = 3

# autodoc / autosummary / napoleon: numpydoc docstrings.
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {'members': True, 'show-inheritance': True}
autodoc_member_order = 'bysource'
autodoc_typehints = 'description'
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
napoleon_use_param = False
napoleon_use_keyword = False

html_theme = 'sphinx_rtd_theme'
html_theme_options = {'navigation_depth': 3, 'collapse_navigation': False}
html_title = 'auv_etc'
html_show_sourcelink = False

# Types named in docstrings that belong to other projects: no inventory of theirs is
# reachable from this machine (intersphinx needs their sites), so -n is told they exist.
nitpick_ignore_regex = [
    ('py:class', r'(numpy|np|pandas|pd|pyarrow|pa|matplotlib|rclpy|rosbags|mcap|dask|'
                 r'argparse|pathlib|collections|typing|dataclasses|concurrent|subprocess|'
                 r'threading|io|os|enum|builtin_interfaces|nav_msgs|geometry_msgs|'
                 r'sensor_msgs|std_msgs|rosgraph_msgs|trajectory_msgs|'
                 r'visualization_msgs)(\..*)?'),
]


def _generate(app):
    """Write the generated reference pages into ``<srcdir>/_generated/``."""
    srcdir = os.fspath(app.srcdir)
    sys.path.insert(0, os.path.join(srcdir, '_tools'))
    import generate  # noqa: E402  (doc/_tools/generate.py)

    generate.write_all(os.path.join(srcdir, '_generated'))


def setup(app):
    app.connect('builder-inited', _generate)
