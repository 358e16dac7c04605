"""Template test of a control-law plugin: copy it into your distribution, change LAW and the bounds.

It runs the installed law through the in-process engine (the same objects the nodes and
the other engines call) and checks what every engine relies on: the law is found by
name, its defaults load, its effort and terms are finite and named, a run repeats
bitwise, and it tracks both of the paper's references. Run it with
``.venv/bin/python -m pytest examples/super_twisting/tests`` once the plugin is installed.
"""

from __future__ import annotations

import numpy as np
import pytest

from arm_controller.analysis.metrics import score_run
from arm_controller.controllers import registry
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir

LAW = "super_twisting"
DURATION = 1.0  # seconds of simulated time per run
MAX_POSITION_RMSE = 1e-3  # rad: what this law must reach on both references (1 s runs: at most 9.6e-5)


def _run(trajectory: str):  # type: ignore[no-untyped-def]
    plant = load_plant(config_dir(), {"duration": DURATION})
    law = load_controller(config_dir(), LAW, {"trajectory": trajectory})
    return run_inprocess(plant, law)


def test_the_law_is_installed_with_its_defaults() -> None:
    assert LAW in registry.controller_types()
    plugin = registry.get(LAW)
    config = load_controller(config_dir(), LAW, {})
    assert isinstance(config, plugin.config_class) and config.controller_type == LAW


@pytest.mark.parametrize("trajectory", ["periodic", "aperiodic"])
def test_it_tracks_the_reference_with_finite_named_outputs(trajectory: str) -> None:
    run = _run(trajectory)
    for name in ("effort", *registry.get(LAW).term_names):
        assert np.isfinite(run.signals[name]).all(), name
    scores = score_run(run)
    assert max(scores.position) < MAX_POSITION_RMSE, scores


def test_a_run_repeats_bitwise() -> None:
    first, second = _run("periodic"), _run("periodic")
    for name, values in first.signals.items():
        assert np.array_equal(values, second.signals[name]), name
