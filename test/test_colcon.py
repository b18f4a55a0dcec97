"""``colcon build`` of a workspace holding this package (colcon-common-extensions from PyPI):
the node executables land in ``install/auv_etc/lib/auv_etc`` (what ``ros2 run`` starts) and
the package is registered in the ament index; ``ros2 run`` (the stand-in of
:mod:`ros2run_standin`, as ros2cli's jazzy ros2run does it) runs them from there. The
launcher's runs through ``ros2 run`` are in test_launcher_faults.py."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import ros2run_standin  # noqa: E402

NODES = ('plant', 'controller', 'leader_broadcaster', 'follower_guidance', 'recorder')

pytestmark = pytest.mark.skipif(not ros2run_standin.COLCON.exists(),
                                reason='colcon-common-extensions not installed '
                                       '(pip install -e .[test])')


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """The built workspace and the environment after ``source install/setup.bash``
    (the package in the ament index and on PYTHONPATH, the stand-in ``ros2`` on PATH)."""
    tmp = tmp_path_factory.mktemp('colcon')
    ws, env = ros2run_standin.colcon_build(tmp)
    return ws, ros2run_standin.workspace_env(ws, tmp / 'bin', env)


def test_colcon_build_installs_executables_and_ament_index(workspace):
    ws, run_env = workspace
    lib = ws / 'install' / 'auv_etc' / 'lib' / 'auv_etc'
    for node in NODES:
        exe = lib / node
        assert exe.is_file() and os.access(exe, os.X_OK), f'{exe} missing'
    index = (ws / 'install' / 'auv_etc' / 'share' / 'ament_index' / 'resource_index'
             / 'packages' / 'auv_etc')
    assert index.is_file()
    share = ws / 'install' / 'auv_etc' / 'share' / 'auv_etc'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'fastdds_localhost.xml').is_file()
    assert (share / 'launch' / 'formation_etc.launch.py').is_file()

    # the launcher finds executables in <prefix>/lib/auv_etc through AMENT_PREFIX_PATH
    code = ('import os, sys; sys.executable = "/nonexistent/python";'
            'from auv_sim.graph.launcher import executable; print(executable("plant")[0])')
    found = subprocess.run([sys.executable, '-c', code], env=run_env, capture_output=True,
                           text=True, timeout=60)
    assert found.returncode == 0, found.stderr
    assert found.stdout.strip() == str(lib / 'plant')


def _ros2(env, *args, timeout=60):
    return subprocess.run(['ros2', *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_ros2_run_starts_the_installed_node_and_exits_with_its_code(workspace):
    """The installed executable is the node: through ``ros2 run`` it starts, parses
    --ros-args and reports the missing scenario parameter (exit 2), which ros2run
    reports as ``[ros2run]: Process exited with failure 2`` and ros2 exits with."""
    from auv_sim.graph.ros_env import lease_domain, ros_environment

    _, env = workspace
    with lease_domain() as lease:
        env = ros_environment(lease.domain_id, env)
        check = _ros2(env, 'run', 'auv_etc', 'plant', '--ros-args', '-r', '__node:=plant')
    assert check.returncode == 2, check.stdout + check.stderr
    assert 'scenario' in check.stdout + check.stderr
    assert check.stdout.splitlines()[-1] == '[ros2run]: Process exited with failure 2'


@pytest.mark.parametrize('args,message', [
    (('run', 'no_such_package', 'plant'), "Package 'no_such_package' not found"),
    (('run', 'auv_etc', 'no_such_node'), 'No executable found'),
])
def test_ros2_run_unknown_package_or_executable_exits_1(workspace, args, message):
    """What ros2cli's main returns as a string: sys.exit prints it on stderr, status 1."""
    result = _ros2(workspace[1], *args)
    assert result.returncode == 1, result
    assert result.stderr.strip() == message
