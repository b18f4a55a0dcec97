## How rosdoc2 (and so docs.ros.org) builds this package's documentation.
## `rosdoc2 build --package-path .` reads this file through package.xml's <rosdoc2> export.
type: 'rosdoc2 config'
version: 1

---

settings: {
    ## The Python packages are auv_sim, auv_control and auv_formation, none named after the
    ## ROS package, so rosdoc2's own search finds no Python source: naming one puts the
    ## checkout on sys.path, which doc/conf.py needs to import the code it documents.
    python_source: 'auv_sim',
    ## doc/reference/api.rst documents all three packages with autosummary; rosdoc2's
    ## sphinx-apidoc would add a second, partial copy of one of them.
    never_run_sphinx_apidoc: true,
}
builders:
    - sphinx: {
        name: 'auv_etc',
        ## doc/ is the whole site, with its own index.rst and conf.py.
        sphinx_sourcedir: 'doc',
        output_dir: '',
      }
