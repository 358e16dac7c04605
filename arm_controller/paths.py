"""Where things live: the parameter files (source tree or installed share directory), and
the output directory of one invocation (created exclusively, never shared)."""

from __future__ import annotations

import errno
import os
import tempfile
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


def new_run_dir(parent: Path, stamp: str) -> Path:
    """Create ``parent/stamp`` (``stamp-2``, ``-3``... when taken) exclusively and return it.

    ``mkdir`` (without exist_ok) fails on an existing name, so two invocations started in the same
    second never share a directory, and an existing one is never reused.
    """
    parent.mkdir(parents=True, exist_ok=True)
    for n in range(1, 10_000):
        path = parent / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise FileExistsError(errno.EEXIST, "no free run directory name", str(parent / stamp))


def existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (where a new directory would go)."""
    path = Path(path).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_writable(path: Path) -> None:
    """OSError (naming ``path``) unless it is, or can be made as, a directory we can write in.

    Nothing is left behind: a missing ``path`` is probed in its nearest existing ancestor.
    """
    where = existing_ancestor(path)
    if not where.is_dir():
        code = errno.EEXIST if where == Path(path).absolute() else errno.ENOTDIR
        raise OSError(code, "it is a file, not a directory" if code == errno.EEXIST else os.strerror(code), str(path))
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=where)
    except OSError as exc:
        raise OSError(exc.errno, f"{where} cannot be written ({exc.strerror})", str(path)) from None
    os.close(fd)
    Path(probe).unlink()


def writable_dir(path: Path) -> Path:
    """Create ``path`` (parents too) if missing and prove a file can be made in it.

    OSError (with the path) when it is a file, lies under a file, or cannot be written.
    """
    path.mkdir(parents=True, exist_ok=True)
    fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=path)
    os.close(fd)
    Path(probe).unlink()
    return path
