"""Up-front bounds of a run: enough samples to score it, memory and disk to hold it (no rclpy).

A run is refused before it starts, with the reason and the estimate, when it is too
short for the metrics or too long for the machine. The per-step figures were measured
on this project's machine (docs/integrity.md, "Bounds"), for the costliest controller
(nftsmc_arbnn, whose ControllerState carries the NN weights):

- in-process engine: peak resident memory grows by 505 B per step (the engine's flat row
  of 30 doubles, the arrays made from it, the metrics' filter), over about 65 MB fixed;
- graph and composed engines: reading the bag back (``bag.read_run``) and scoring it
  grows the tool's memory by 1,690 B per step (pid: 1,420); the bag, zstd chunks, takes
  431 B per step on disk (the aperiodic run; periodic 412, pid 204: ``arm-experiment
  --engine composed --duration 10`` and the size of each bag directory).

Each estimate is taken with :data:`MARGIN` before it is compared with MemAvailable
(``/proc/meminfo``) or the free space of the output directory's disk
(``shutil.disk_usage``).
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

from arm_controller.paths import existing_ancestor
from arm_sim.params import ConfigError

MIN_SCORED_STEPS = 2  # metrics.score: dt and the velocity filter need two samples
INPROCESS_BYTES_PER_STEP = 505
INPROCESS_FIXED_BYTES = 65_000_000
READBACK_BYTES_PER_STEP = 1_690
READBACK_FIXED_BYTES = 75_000_000
BAG_BYTES_PER_STEP = 431
BAG_FIXED_BYTES = 1_000_000  # metadata, parameter files and logs of one run
MARGIN = 1.25
RECORDING_ENGINES = ("graph", "composed")
# batch engine (arm_controller.engines.batch): runs at once (one chunk) and bytes per step
# of each (the disturbance, position and velocity errors, command, weight norm: 9 doubles).
BATCH_CHUNK = 64
BATCH_BYTES_PER_STEP = 72
BATCH_FIXED_BYTES = 150_000_000  # numba and the compiled kernels


def memory_available() -> int | None:
    """MemAvailable of ``/proc/meminfo`` in bytes, or None where it cannot be read."""
    try:
        with Path("/proc/meminfo").open(encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def disk_free(path: Path) -> int:
    """Free bytes on the disk that holds (or would hold) ``path``."""
    return shutil.disk_usage(existing_ancestor(path)).free


def size(n: float) -> str:
    """A byte count for people: 1.2 GB, 340 MB, 12 kB."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def check_samples(steps: int, dt: float, duration: float, key: str, source: str = "") -> None:
    """Refuse a run with fewer samples than the metrics need."""
    if steps < MIN_SCORED_STEPS:
        raise ConfigError(
            key,
            f"got {duration:g} s = {steps} step(s) of dt = {dt:g} s; a run needs at least "
            f"{MIN_SCORED_STEPS} samples to be scored (duration >= {MIN_SCORED_STEPS * dt:g} s)",
            source,
        )


def memory_estimate(engine: str, steps: int) -> int:
    """Peak bytes one run needs in the tool's process, margin included."""
    if engine in RECORDING_ENGINES:
        need = READBACK_FIXED_BYTES + READBACK_BYTES_PER_STEP * steps
    elif engine == "batch":  # per run of a chunk; the fixed part once per chunk is within it
        need = BATCH_FIXED_BYTES // BATCH_CHUNK + BATCH_BYTES_PER_STEP * steps
    else:
        need = INPROCESS_FIXED_BYTES + INPROCESS_BYTES_PER_STEP * steps
    return int(MARGIN * need)


def disk_estimate(steps: Sequence[int]) -> int:
    """Bytes the bags of runs of ``steps`` take on disk, margin included."""
    return int(MARGIN * sum(BAG_FIXED_BYTES + BAG_BYTES_PER_STEP * n for n in steps))


def check_memory(engine: str, steps: int, key: str, available: int | None, workers: int = 1) -> None:
    """Refuse when ``workers`` runs of ``steps`` at once would not fit in ``available`` bytes."""
    if available is None:
        return
    need = workers * memory_estimate(engine, steps)
    if need > available:
        per = "" if workers == 1 else f" ({workers} runs at once)"
        raise ConfigError(
            key,
            f"a run of {steps:,} steps needs about {size(need)} of memory{per} ({engine} engine, "
            f"margin {MARGIN:g}); {size(available)} available: choose a shorter duration",
        )


def check_disk(steps: Sequence[int], directory: Path, key: str, free: int) -> None:
    """Refuse when the bags of ``steps`` would not fit in the ``free`` bytes of ``directory``'s disk."""
    need = disk_estimate(steps)
    if need > free:
        raise ConfigError(
            key,
            f"{len(steps)} bag(s) of {max(steps):,} steps need about {size(need)} on disk (margin {MARGIN:g}); "
            f"{existing_ancestor(directory)} has {size(free)} free: choose a shorter duration or another "
            f"--output-dir",
        )
