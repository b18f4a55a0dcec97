"""``colcon build`` of a workspace holding this package (colcon-common-extensions from PyPI):
the node executables land in ``install/auv_etc/lib/auv_etc`` (what ``ros2 run`` starts) and
the package is registered in the ament index."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / 'colcon'
NODES = ('plant', 'controller', 'leader_broadcaster', 'follower_guidance', 'recorder')


def _copy_package(dst: Path) -> None:
    ignore = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', 'runs',
                                    '__pycache__', '*.egg-info', '.pytest_cache')
    shutil.copytree(REPO, dst, ignore=ignore)


def _colcon_build(tmp_path: Path) -> tuple[Path, dict]:
    """A workspace ``tmp_path/ws`` holding a copy of this package, built with colcon;
    returns it and the environment it was built with."""
    ws = tmp_path / 'ws'
    _copy_package(ws / 'src' / 'auv_etc')
    env = dict(os.environ)
    env['AUV_ETC_NO_ROS_WHEELS'] = '1'     # the underlay (here: the venv) provides rclpy
    env['PATH'] = f'{COLCON.parent}{os.pathsep}{env.get("PATH", "")}'
    result = subprocess.run([str(COLCON), 'build', '--packages-select', 'auv_etc',
                             '--event-handlers', 'console_direct-'],
                            cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return ws, env


@pytest.mark.skipif(not COLCON.exists(), reason='colcon-common-extensions not installed '
                    '(pip install -e .[test])')
def test_colcon_build_installs_executables_and_ament_index(tmp_path):
    ws, env = _colcon_build(tmp_path)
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

    # the installed executable is the node: it starts, parses --ros-args and reports a
    # missing scenario parameter (exit 2) instead of an import error
    run_env = dict(env)
    site = next((ws / 'install' / 'auv_etc' / 'lib').glob('python3*/site-packages'))
    run_env['PYTHONPATH'] = os.pathsep.join([str(site), run_env.get('PYTHONPATH', '')])
    run_env['AMENT_PREFIX_PATH'] = str(ws / 'install' / 'auv_etc')
    from auv_sim.ros_env import lease_domain, ros_environment

    with lease_domain() as lease:
        run_env = ros_environment(lease.domain_id, run_env)
        check = subprocess.run([str(lib / 'plant'), '--ros-args', '-r', '__node:=plant'],
                               env=run_env, capture_output=True, text=True, timeout=60)
    assert check.returncode == 2, check.stdout + check.stderr
    assert 'scenario' in check.stdout + check.stderr

    # the launcher finds executables in <prefix>/lib/auv_etc through AMENT_PREFIX_PATH
    code = ('import os, sys; sys.executable = "/nonexistent/python";'
            'from auv_sim.launcher import executable; print(executable("plant")[0])')
    found = subprocess.run([sys.executable, '-c', code], env=run_env, capture_output=True,
                           text=True, timeout=60)
    assert found.returncode == 0, found.stderr
    assert found.stdout.strip() == str(lib / 'plant')


# ``ros2 run PKG EXE [args]`` as ros2run does it: the package's prefix from the ament index
# (AMENT_PREFIX_PATH), then exec ``<prefix>/lib/PKG/EXE``. ros2cli is not on PyPI, so this
# stand-in is the only ``ros2`` here; it logs each call so the test can see it was used.
ROS2_STANDIN = '''#!{python}
import os, sys
from ament_index_python.packages import get_package_prefix
if sys.argv[1:2] != ['run'] or len(sys.argv) < 4:
    sys.exit('usage: ros2 run PACKAGE EXECUTABLE [args]')
package, exe = sys.argv[2], sys.argv[3]
path = os.path.join(get_package_prefix(package), 'lib', package, exe)
with open(os.environ['ROS2_STANDIN_LOG'], 'a') as log:
    log.write(path + '\\n')
os.execv(path, [path] + sys.argv[4:])
'''


@pytest.mark.skipif(not COLCON.exists(), reason='colcon-common-extensions not installed '
                    '(pip install -e .[test])')
def test_launcher_via_ros2_run_starts_the_colcon_installed_nodes(tmp_path):
    ws, env = _colcon_build(tmp_path)
    prefix = ws / 'install' / 'auv_etc'
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    bindir = tmp_path / 'bin'
    bindir.mkdir()
    ros2 = bindir / 'ros2'
    ros2.write_text(ROS2_STANDIN.format(python=sys.executable))
    ros2.chmod(0o755)
    log = tmp_path / 'ros2_calls.log'
    env.update(PATH=f'{bindir}{os.pathsep}{env.get("PATH", "")}',
               AMENT_PREFIX_PATH=str(prefix), ROS2_STANDIN_LOG=str(log),
               PYTHONPATH=os.pathsep.join([str(site), env.get('PYTHONPATH', '')]))
    out = tmp_path / 'run'
    run = subprocess.run([sys.executable, '-m', 'auv_sim.cli', 'run', 'formation_etc',
                          '--set', 'duration=1', '--via-ros2-run', '--json', '--quiet',
                          '--out', str(out)], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    calls = log.read_text().split()
    lib = prefix / 'lib' / 'auv_etc'
    # every node of the graph went through ros2 run, to the colcon-installed executable
    assert sorted(calls) == sorted(str(lib / n) for n in
                                   ('plant', 'controller', 'controller', 'controller',
                                    'leader_broadcaster', 'follower_guidance',
                                    'follower_guidance', 'recorder'))
    summary = json.loads(run.stdout)
    assert summary['graph']['topic_counts']['/leader/odom'] == 101
