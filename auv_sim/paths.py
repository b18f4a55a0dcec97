"""Where the installed or checked-out package keeps its shared files (config, launch)."""
from __future__ import annotations

import sys
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parents[1]


def share_dir() -> Path:
    """``share/auv_etc`` of a colcon or pip install, else the checkout itself."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory('auv_etc')))
    except Exception:  # noqa: BLE001 - not installed through ament: fall through
        pass
    candidates += [_CHECKOUT, Path(sys.prefix) / 'share' / 'auv_etc']
    for candidate in candidates:
        if (candidate / 'config' / 'fastdds_localhost.xml').is_file():
            return candidate
    return _CHECKOUT


def config_dir() -> Path:
    """The folder of the scenario presets and the Fast DDS profile (``config/``)."""
    return share_dir() / 'config'
