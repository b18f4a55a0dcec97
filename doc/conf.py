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
import importlib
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
exclude_patterns = ['_build', '_generated', '_tools', 'examples', 'Thumbs.db', '.DS_Store',
                    # what rosdoc2 writes beside this site for packages without one of their
                    # own (its index's README, links and standard documents; 0.2's copy of
                    # doc/ as user_docs): this site has its own index and changelog
                    'README.md', 'CHANGELOG.rst', '__*.rst', 'standard_docs', 'user_docs']
templates_path = []

# MyST: $...$ and $$...$$ maths (rendered by mathjax), ::: fences, definition lists, and
# anchors for the headings down to ### so that [text](page.md#a-heading) links resolve.
myst_enable_extensions = ['dollarmath', 'amsmath', 'colon_fence', 'deflist']
myst_heading_anchors = 3

# autodoc / autosummary / napoleon: numpydoc docstrings.
autosummary_generate = True
autosummary_imported_members = False
# Each object is documented once, on the page of the module that defines it: a package's
# __all__ re-exports its submodules' names for callers, and documenting them there too
# would describe every such class twice and make a short reference to it ambiguous. The
# autosummary tables list the same members (defined here, public).
autodoc_default_options = {'members': True, 'show-inheritance': True,
                           'ignore-module-all': True}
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
# doc/_static/auv_etc.css: table cells that wrap (the theme keeps each on one line).
html_static_path = ['_static']
html_css_files = ['auv_etc.css']

# Types named in docstrings that belong to other projects: no inventory of theirs is
# reachable from this machine (intersphinx needs their sites), so -n is told they exist.
nitpick_ignore_regex = [
    ('py:class', r'(numpy|np|pandas|pd|pyarrow|pa|matplotlib|rclpy|rosbags|mcap|dask|'
                 r'distributed|numba|argparse|pathlib|collections|typing|dataclasses|'
                 r'concurrent|subprocess|threading|io|os|enum|builtin_interfaces|nav_msgs|'
                 r'geometry_msgs|sensor_msgs|std_msgs|rosgraph_msgs|trajectory_msgs|'
                 r'visualization_msgs)(\..*)?'),
    # numpy's and pathlib's classes by the short names the docstrings' types use
    ('py:class', r'(ndarray|Path)'),
    # a private class (not documented, by design) named by a public signature's annotation
    ('py:class', r'auv_\w+(\.\w+)*\._\w+'),
]


def _generate(app):
    """Write the generated reference pages into ``<srcdir>/_generated/``."""
    srcdir = os.fspath(app.srcdir)
    sys.path.insert(0, os.path.join(srcdir, '_tools'))
    import generate  # noqa: E402  (doc/_tools/generate.py)

    generate.write_all(os.path.join(srcdir, '_generated'))


def _skip_tuple_fields(app, what, name, obj, skip, options):
    """A NamedTuple's fields are described by its docstring's Attributes section; the
    getters Python makes for them ("Alias for field number 0") would describe them twice."""
    if what == 'class' and type(obj).__name__ == '_tuplegetter':
        return True
    return None


# numpydoc has no inline type in an attribute's docstring (its type is its annotation), but
# napoleon reads the text before a first colon of a data, attribute or property docstring as
# a Google-style type: "Integer state: offered, ..." would show "Integer state" as the type.
# These docstrings are prose with no numpydoc sections, so napoleon is kept off them: the
# lines autodoc hands napoleon are put back as they were once it has run.
_PROSE = ('attribute', 'data', 'property')
_prose_lines = {}


def _before_napoleon(app, what, name, obj, options, lines):
    if what in _PROSE:
        _prose_lines[id(lines)] = list(lines)


def _after_napoleon(app, what, name, obj, options, lines):
    if what in _PROSE and id(lines) in _prose_lines:
        lines[:] = _prose_lines.pop(id(lines))


_PACKAGES = ('auv_sim', 'auv_control', 'auv_formation')


def _reexported_name(app, env, node, contnode):
    """A package re-exports names for callers (``auv_sim.engine.run_scenario`` is
    ``auv_sim.engine.run.run_scenario``, ``auv_sim.scenario.ScenarioError`` is
    ``auv_sim.validation.ScenarioError``), and the API documents each object once, in the
    module that defines it: a reference by a re-exporting path resolves to that object."""
    if node.get('refdomain') != 'py':
        return None
    package, _, name = node.get('reftarget', '').rpartition('.')
    if not package.startswith(_PACKAGES):
        return None
    try:
        obj = getattr(importlib.import_module(package), name)
    except (ImportError, AttributeError):
        return None
    domain = env.get_domain('py')
    found = []
    for full in domain.objects:
        module, _, last = full.rpartition('.')
        if last == name and module.startswith(_PACKAGES) and full != node['reftarget']:
            try:
                if getattr(importlib.import_module(module), name) is obj:
                    found.append(full)
            except (ImportError, AttributeError):
                continue
    if len(found) != 1:
        return None
    return domain.resolve_xref(env, node['refdoc'], app.builder, node['reftype'], found[0],
                               node, contnode)


def setup_autodoc(app):
    """The autodoc hooks (also used by a build of the API pages alone)."""
    app.connect('autodoc-skip-member', _skip_tuple_fields)
    app.connect('missing-reference', _reexported_name)
    # napoleon's own handler runs at the default priority, 500
    app.connect('autodoc-process-docstring', _before_napoleon, priority=400)
    app.connect('autodoc-process-docstring', _after_napoleon, priority=600)


def setup(app):
    setup_autodoc(app)
    app.connect('builder-inited', _generate)
