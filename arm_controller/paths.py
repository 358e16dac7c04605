"""Where the parameter files live: the source tree, or the installed share directory."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = "arm_controller"


def config_dir() -> Path:
    """``$ARM_CONTROLLER_CONFIG_DIR``, else the repo's ``config/``, else share/arm_controller/config."""
    env = os.environ.get("ARM_CONTROLLER_CONFIG_DIR")
    if env:
        return Path(env)
    source = Path(__file__).resolve().parent.parent / "config"
    if source.is_dir():
        return source
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(PACKAGE)) / "config"
