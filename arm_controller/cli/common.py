"""What every command-line tool shares: exit statuses, one-line errors, signals (no rclpy).

Exit statuses (documented once, in docs/integrity.md):

====  ==========================================================================
0     success
1     a run failed (diverged, timed out, a node died); the others were scored
2     bad input or a bad environment (parameter, bag, path, disk, domain), one line
128+N ended by signal N: 129 SIGHUP, 130 SIGINT (Ctrl-C), 143 SIGTERM
====  ==========================================================================

:func:`guard` runs a tool's ``main`` so that it never ends in a traceback for a
reason outside the program: a closed stdout (``BrokenPipeError``), an ``OSError`` on
a path (named with its reason), no free ROS domain (``NoFreeDomainError``), or a
signal. While it runs, SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` in the
main thread, so ``with`` blocks (processes, bags, leases) unwind and close what they
hold before the tool exits with ``128 + signal`` (also when a C extension wrapped the
Interrupted in a ``SystemError``: :func:`interrupted_cause`). A ``ConfigError`` that
reaches it (a broken or ambiguous plugin, say) is one line and exit 2 too.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from arm_controller import arms
from arm_controller.controllers import registry
from arm_controller.controllers.listing import LawListingParser
from arm_controller.engines.isolation import NoFreeDomainError
from arm_controller.errors import describe_os_error
from arm_controller.limits import ensure_open_files
from arm_controller.signals import Interrupted, exit_for_signal, signals_raise
from arm_controller.wire import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_FAILED  # re-exported for the tools
from arm_sim import model
from arm_sim.params import ConfigError

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_OK",
    "EXIT_RUN_FAILED",
    "LawListingParser",
    "add_arm_option",
    "check_arm",
    "check_arm_files",
    "guard",
    "require_stdout",
    "skipped_note",
]

def _quiet_stdout() -> None:
    """After a closed stdout, make the interpreter's final flush a no-op."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def guard(prog: str, main: Callable[[], int]) -> int:
    """Run ``main()`` and turn what ends it from outside into one line and an exit status."""
    try:
        with signals_raise():
            ensure_open_files()  # too few: one true line here, not a misleading error later
            code = main()
            if sys.stdout is not None:
                sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
            return code
    except (Interrupted, SystemError) as exc:  # SystemError: an Interrupted a C extension wrapped
        return exit_for_signal(prog, exc)
    except BrokenPipeError:
        _quiet_stdout()
        print(f"{prog}: standard output closed; output lost", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"{prog}: {describe_os_error(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except NoFreeDomainError as exc:  # every ROS domain leased or in use: the environment, not the input
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ConfigError as exc:  # e.g. a broken or ambiguous plugin met where the tool did not expect one
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def skipped_note(prog: str, given: str | None) -> None:
    """Without ``--controllers`` (``given`` None), one line per registered law left out of the
    default because it cannot be used (``skipping law broken (broken: <dist> <version>: <error>)``)."""
    if given is None:
        for name, why in registry.broken().items():
            print(f"{prog}: skipping law {name} ({why})", file=sys.stderr)


def require_stdout() -> None:
    """Raise OSError (one line through :func:`guard`, exit 2) when stdout was closed at start.

    With ``>&-`` Python sets ``sys.stdout`` to None and ``print`` drops the results
    silently; fd 1 is also free, so the next file opened would take it. Call this before
    any work, in tools whose results go to stdout.
    """
    if sys.stdout is None:
        raise OSError(errno.EBADF, "standard output is closed; the results would be lost (use > FILE)")


def add_arm_option(parser: argparse.ArgumentParser) -> None:
    """``--arm NAME|PATH.urdf`` (docs/arms.md), the same in every tool that takes it."""
    parser.add_argument("--arm", default=None, metavar="NAME|PATH.urdf",
                        help=f"the arm: a shipped one ({', '.join(arms.shipped())}; urdf/NAME.urdf, installed to "
                             f"share/arm_controller/urdf) or a URDF file (default {arms.DEFAULT_ARM}, the paper's, as "
                             "model.yaml configures it); the laws' joint_names must be its joints (docs/arms.md)")


def check_arm(spec: str | None, plant: Any, laws: Mapping[str, Any], directory: Path) -> str:
    """``--arm``: the URDF read and checked (arm_controller.arms), the laws' joint names against
    its joints; the path the plant node is given (absolute: the nodes may run elsewhere), or ""
    without ``--arm`` (the plant's default, the paper's arm as model.yaml configures it, whose
    dynamics are not compared with the URDF: ``--set plant.m1=...`` changes the model).

    ``plant``: the run's PlantConfig; ``laws``: law name -> its ControllerConfig."""
    default = str(model.urdf_path(plant.model_urdf)) if plant.model_urdf else arms.DEFAULT_ARM  # the model's arm
    arm = arms.load(default if spec is None else spec)
    arms.check_runnable(arm, plant, dynamics=spec is not None)
    for name, config in laws.items():
        arms.check_joint_names(arm, config.joint_names, "joint_names", str(registry.parameter_file(directory, name)))
    return "" if spec is None else str(Path(arm.source).resolve())


def check_arm_files(spec: str | None, directory: Path, controllers: Sequence[str]) -> str:
    """:func:`check_arm` against the parameter files of ``directory`` (model, plant, each law's)."""
    from arm_controller.engines.experiment import load_controller, load_plant

    laws = {c: load_controller(directory, c, {"trajectory": "periodic"}) for c in controllers}
    return check_arm(spec, load_plant(directory, {}), laws, directory)
