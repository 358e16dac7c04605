"""Recover a bag whose recorder was killed: every message of every complete MCAP chunk.

A recorder that dies without closing its bag (SIGKILL, OOM killer, power cut of the
process) leaves ``<bag>/<bag>.mcap`` without summary or footer and no ``metadata.yaml``:
rosbags and ``mcap``'s seeking reader refuse it. The data section is intact up to the
last chunk written (rosbags' writer closes a chunk every MiB of messages, zstd-compressed
by default, and writes the schemas and channels into the chunk where they first appear;
each chunk's CRC is checked once it is decompressed), so the file can be read
front to back, chunk by chunk, with ``mcap``'s :class:`~mcap.stream_reader.StreamReader`
until the truncated record; those messages are rewritten unchanged (CDR bytes, log
times, topics, types, offered QoS) into a new, complete rosbag2 bag.

    python -m arm_controller.cli.recover BROKEN_BAG [RECOVERED_BAG]

``RECOVERED_BAG`` defaults to ``BROKEN_BAG-recovered``. Prints one line: the messages
recovered per topic and why reading stopped. Exit status 0 when something was recovered,
1 when nothing could be, 2 on bad arguments, a refused bag (a metadata.yaml with YAML
aliases or duplicate keys), a bag still being recorded (its recorder holds a lock on the
.mcap, or another process has it open for writing) or an output that cannot be written
(one line). The broken bag is left untouched.

The new bag is written under a temporary directory beside the target
(``.<name>.recovering-<pid>/<name>``) and renamed into place at the end, so a failure
(unwritable place, full disk, a signal) leaves nothing behind and a retry works. It
is written as the recorder writes (zstd chunks with CRCs, rosbag2's channel metadata)
and carries a run status (:mod:`arm_controller.bags.runstatus`): the source's own
status when it had one and every message it counted was recovered, else
``interrupted`` with the detail "recovered by arm-bag-recover", the recorded steps
(its /controller_state messages) and the planned ones (from the run's
``params/<name>-recorder.yaml``, when it is beside the bag).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from arm_controller import wire
from arm_controller.bags.read import BagError
from arm_controller.bags.recover import PROG, OutputError, RecoveryError, recover


def main(argv: Sequence[str] | None = None) -> int:
    """``arm-bag-recover``: recover a broken bag; the exit status (see the module docstring)."""
    from arm_controller.cli.common import guard

    return guard(PROG, lambda: _main(argv))


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-bag-recover``."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("bag", type=Path, help="the broken bag (directory or .mcap file)")
    parser.add_argument("output", type=Path, nargs="?", help="the new bag (default: BAG-recovered)")
    return parser


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        result = recover(args.bag, args.output)
    except OutputError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return wire.EXIT_BAD_INPUT
    except RecoveryError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return wire.EXIT_RUN_FAILED
    except BagError as exc:  # a bag refused before reading (e.g. its metadata.yaml)
        print(f"{PROG}: {exc}", file=sys.stderr)
        return wire.EXIT_BAD_INPUT
    print(result.summary())
    sys.stdout.flush()  # a closed stdout fails here, inside guard (one line), not at exit
    return 0


if __name__ == "__main__":
    sys.exit(main())
