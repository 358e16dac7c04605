"""Compile every paper law, the plant and the batch loop once, into the on-disk cache.

``python -m arm_controller.engines.warmup`` (``make test`` runs it first): a tool, node or
test that starts afterwards loads the compiled code in about a second instead of
compiling it (tens of seconds on a loaded machine, once per machine and source change).
"""

from __future__ import annotations

import sys
import time

LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")


def main() -> int:
    """Run each paper law 10 ms in process and on the batch engine, and the shipped arms'
    kinematics (the recorder's /tf); print the time it took."""
    started = time.perf_counter()
    from arm_controller.engines.batch import Job, run_batch
    from arm_controller.engines.experiment import load_controller, load_plant
    from arm_controller.engines.inprocess import run_inprocess
    from arm_controller.paths import config_dir

    plant = load_plant(config_dir(), {"duration": 0.01})
    jobs = [Job(plant, load_controller(config_dir(), law, {})) for law in LAWS]
    for job in jobs:
        run_inprocess(job.plant, job.controller)
    list(run_batch(jobs))
    import numpy as np

    from arm_controller import arms
    from arm_sim.links import joint_transforms

    for name in arms.shipped():  # what the plant and the recorder compile at start (the arm, its /tf)
        arm = arms.load(name)
        joint_transforms(arm.links, arm.chain, np.zeros(arm.chain.n_joints))
    print(f"compiled kernels ready ({time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
