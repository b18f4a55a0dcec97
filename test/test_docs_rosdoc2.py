"""The documentation builds the way rosdoc2 (docs.ros.org) builds a ROS 2 package.

What rosdoc2 does, read from its source (ros-infrastructure/rosdoc2,
``rosdoc2/verbs/build/builders/sphinx_builder.py`` and ``parse_rosdoc2_yaml.py``):

- package.xml's ``<export><rosdoc2>`` names the config file; its first YAML document says
  ``type: 'rosdoc2 config'`` and ``version: 1``; ``sphinx_sourcedir`` makes that folder the
  Sphinx source, which rosdoc2 *copies* into its build folder and builds there;
- the user's conf.py is renamed ``__conf.py`` and *exec*'d from a generated wrapping conf.py
  in that copy, with the copy as the working directory: ``__file__`` is the wrapper's;
- any extension not on its allowlist is removed (``allowed_extensions`` below, as listed in
  the wrapping conf.py template); ``python_source`` puts that folder's parent on sys.path;
- sphinx-build runs without -W, so the site must not rely on rosdoc2 failing either.

Both rosdoc2 0.2.1 (PyPI) and the main branch, run by hand in scratch environments, built
this site with exit 0 (the main branch without a warning once its standard-document pages
were excluded).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / 'doc'

#: rosdoc2's allowlist (its wrapping conf.py template), extensions shipped with Sphinx and
#: the two rosdoc2 installs.
ROSDOC2_ALLOWED = {
    'sphinx.ext.autodoc', 'sphinx.ext.autosectionlabel', 'sphinx.ext.autosummary',
    'sphinx.ext.coverage', 'sphinx.ext.doctest', 'sphinx.ext.duration',
    'sphinx.ext.extlinks', 'sphinx.ext.githubpages', 'sphinx.ext.graphviz',
    'sphinx.ext.ifconfig', 'sphinx.ext.imgconverter', 'sphinx.ext.inheritance_diagram',
    'sphinx.ext.intersphinx', 'sphinx.ext.linkcode', 'sphinx.ext.napoleon', 'sphinx.ext.todo',
    'sphinx.ext.viewcode', 'sphinx.ext.imgmath', 'sphinx.ext.mathjax', 'myst_parser',
    'sphinx_rtd_theme',
}


def exec_conf(cwd: Path) -> dict:
    """doc/conf.py exec'd as rosdoc2's wrapper does: from another folder, into a namespace
    whose ``__file__`` is not conf.py's."""
    namespace = {'__file__': str(cwd / 'conf.py'), '__name__': 'conf'}
    old = os.getcwd()
    os.chdir(cwd)
    try:
        exec((DOC / 'conf.py').read_text(), namespace)
    finally:
        os.chdir(old)
    return namespace


def test_conf_py_uses_only_extensions_rosdoc2_keeps(tmp_path):
    conf = exec_conf(tmp_path)
    assert set(conf['extensions']) <= ROSDOC2_ALLOWED, (
        set(conf['extensions']) - ROSDOC2_ALLOWED)
    assert callable(conf['setup'])
    assert conf['html_theme'] == 'sphinx_rtd_theme'   # the theme rosdoc2 forces anyway


def test_the_rosdoc2_config_names_doc_and_the_code():
    root = ET.parse(REPO / 'package.xml').getroot()
    config = root.find('export/rosdoc2').text
    attic, body = yaml.safe_load_all((REPO / config).read_text())
    assert attic == {'type': 'rosdoc2 config', 'version': 1}
    assert (REPO / body['settings']['python_source'] / '__init__.py').is_file()
    sphinx, = [b['sphinx'] for b in body['builders'] if 'sphinx' in b]
    source = REPO / sphinx['sphinx_sourcedir']
    assert (source / 'index.rst').is_file() and (source / 'conf.py').is_file()
    assert root.find('export/build_type').text == 'ament_python'


def test_a_copy_of_doc_elsewhere_builds_its_generated_pages(tmp_path):
    """rosdoc2 builds a copy of doc/ in its own folder: the generated reference pages and
    the changelog (from the package's CHANGELOG.rst) must come out there too. The API pages
    are left out here (make docs builds them): this is about the copy."""
    copy = tmp_path / 'wrapped_sphinx_directory'
    shutil.copytree(DOC, copy, ignore=shutil.ignore_patterns('_build', '_generated',
                                                             'generated'))
    (copy / 'reference' / 'api.rst').write_text('API\n===\n\nBuilt by make docs.\n')
    out = tmp_path / 'html'
    done = subprocess.run([sys.executable, '-m', 'sphinx', '-q', '-b', 'html', '-d',
                           str(tmp_path / 'doctrees'), str(copy), str(out)],
                          cwd=copy, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert 'CRITICAL' not in done.stderr and 'ERROR' not in done.stderr, done.stderr[-3000:]
    assert 'Forthcoming' in (out / 'changelog.html').read_text()
    assert 'actuator_trigger.C' in (out / 'reference' / 'scenario.html').read_text()
    assert '--set' in (out / 'reference' / 'cli.html').read_text()
    assert 'leader_broadcaster' in (out / 'reference' / 'nodes.html').read_text()
