"""One source of math: the compiled functions are the Python ones.

``NUMBA_DISABLE_JIT=1`` runs the very source of the plant's and the laws' functions at
Python speed; every sample of every paper law, in process and in the batch engine, is
then the compiled run's, bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from arm_controller.engines.batch import Job, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import record_sample, run_inprocess
from arm_controller.paths import config_dir
from arm_controller.result import SIGNALS, RunResult

PAPER_LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")


def digests(duration: float) -> dict[str, str]:
    """sha256 of every signal and the weight norm of each law's in-process and batch run (aperiodic)."""
    def digest(result: RunResult) -> str:
        h = hashlib.sha256()
        for name in sorted(result.signals):
            h.update(name.encode() + np.ascontiguousarray(result.signals[name]).tobytes())
        h.update(result.nn_weight_norm.tobytes())
        return h.hexdigest()

    plant = load_plant(config_dir(), {"duration": duration, "seed": 3})
    out = {}
    for law in PAPER_LAWS:
        control = load_controller(config_dir(), law, {"trajectory": "aperiodic"})
        out[f"{law}/inprocess"] = digest(run_inprocess(plant, control))
        (outcome,) = run_batch([Job(plant, control)], record=True)
        assert outcome.result is not None
        out[f"{law}/batch"] = digest(outcome.result)
    return out


def test_disabling_numba_gives_the_same_numbers_at_python_speed() -> None:
    compiled = digests(0.02)
    assert all(compiled[f"{law}/inprocess"] == compiled[f"{law}/batch"] for law in PAPER_LAWS)
    code = ("import json, numba; from arm_controller.controllers.pid import kernel as pid; "
            "from test_one_source import digests; "
            "assert numba.config.DISABLE_JIT and type(pid.step).__name__ == 'function'; "
            "print(json.dumps(digests(0.02)))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=False,
                          env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, cwd=Path(__file__).resolve().parent)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == compiled


def test_the_record_row_follows_signals() -> None:
    """record_sample (the in-process and batch engines' row) writes SIGNALS in order, then the terms."""
    assert SIGNALS == ("position", "velocity", "true_velocity", "reference_position", "reference_velocity",
                       "reference_acceleration", "effort", "applied_effort")
    x, ref, applied = np.array([1.0, 2.0, 3.0, 4.0]), np.arange(6.0).reshape(3, 2) + 10, np.array([7.0, 8.0])
    out = np.arange(8.0).reshape(4, 2) + 20  # effort, velocity, two terms
    row = np.zeros((len(SIGNALS) + 2, 2))
    record_sample(row, x, ref, out, applied)
    assert row.tolist() == [[1, 2], [22, 23], [3, 4], [10, 11], [12, 13], [14, 15], [20, 21], [7, 8], [24, 25],
                            [26, 27]]
