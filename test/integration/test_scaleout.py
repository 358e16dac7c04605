"""Isolation and scale-out: concurrent experiments on one machine, plant and controller on two "hosts".

- Two graph runs started at the same time (threads) take distinct domain ids
  (DomainLease) and both bags hold exactly their own run, bit-identical to the in-process
  engine: no cross-talk.
- Plant in one network namespace, controller and recorder in another, joined by a veth
  pair (10.200.<domain>.1/2, addresses that exist only inside the namespaces this test
  creates), discovery limited to that subnet, UDP only (no shared memory between the
  "hosts"): the run completes with the same samples as the in-process engine. Skipped,
  with the reason, where namespaces cannot be created; the namespaces are deleted in
  every case.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from graph_helpers import Graph, plant_values

from arm_controller.bags.read import read_run
from arm_controller.engines import graph
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess, start_on_reference
from arm_controller.engines.isolation import DomainLease
from arm_controller.paths import config_dir
from arm_controller.result import RunResult
from arm_sim.params import to_parameters

DURATION = 0.1  # 1000 lockstep steps


def _assert_same(result: RunResult, reference: RunResult) -> None:
    assert result.steps == reference.steps
    assert np.array_equal(result.time, reference.time)
    for name in ("position", "velocity", "effort", "u_tde", "tde_estimate", "reference_position"):
        assert np.array_equal(result.signals[name], reference.signals[name]), name


def test_two_experiments_at_once_do_not_cross_talk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    leases: list[int] = []

    class RecordingLease(DomainLease):
        def acquire(self) -> int:
            domain = super().acquire()
            leases.append(domain)
            return domain

    monkeypatch.setattr(graph, "DomainLease", RecordingLease)
    runs = {"pid": "periodic", "nftsmc_tde": "aperiodic"}
    results: dict[str, Any] = {}
    spans: dict[str, tuple[float, float]] = {}

    def run(ctype: str, trajectory: str) -> None:
        plant = load_plant(config_dir(), {"duration": DURATION})
        controller = load_controller(config_dir(), ctype, {"trajectory": trajectory})
        started = time.monotonic()
        try:
            results[ctype] = (graph.run_graph(plant, controller, tmp_path / ctype), plant, controller)
        except Exception as exc:
            results[ctype] = exc
        spans[ctype] = (started, time.monotonic())

    threads = [threading.Thread(target=run, args=item, daemon=True) for item in runs.items()]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120.0)
        assert not thread.is_alive(), "a graph run did not finish"
    assert len(leases) == 2 and len(set(leases)) == 2, leases
    (a0, a1), (b0, b1) = spans.values()
    assert a0 < b1 and b0 < a1, "the runs did not overlap"
    for ctype, trajectory in runs.items():
        outcome = results[ctype]
        assert not isinstance(outcome, Exception), f"{ctype}: {outcome}"
        (result, bag), plant, controller = outcome
        assert result.controller == ctype
        _assert_same(result, run_inprocess(start_on_reference(plant, trajectory), controller))
        assert read_run(bag).steps == plant.steps


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10.0, check=False)


def test_plant_and_controller_in_two_network_namespaces(tmp_path: Path) -> None:
    if shutil.which("ip") is None:
        pytest.skip("iproute2 ('ip') is not installed: apt-get install -y iproute2")
    if os.geteuid() != 0:
        pytest.skip("creating network namespaces needs root")
    tag = f"{os.getpid() % 100000}"
    ns_plant, ns_ctrl = f"armP{tag}", f"armC{tag}"
    veth_plant, veth_ctrl = f"vaP{tag}", f"vaC{tag}"
    plant = start_on_reference(load_plant(config_dir(), {"duration": DURATION}), "periodic")
    controller = load_controller(config_dir(), "nftsmc_tde", {})
    with DomainLease() as lease:
        subnet = f"10.200.{lease.domain_id}"
        try:
            for step in (
                ("netns", "add", ns_plant), ("netns", "add", ns_ctrl),
                ("link", "add", veth_plant, "type", "veth", "peer", "name", veth_ctrl),
                ("link", "set", veth_plant, "netns", ns_plant), ("link", "set", veth_ctrl, "netns", ns_ctrl),
                ("-n", ns_plant, "addr", "add", f"{subnet}.1/24", "dev", veth_plant),
                ("-n", ns_ctrl, "addr", "add", f"{subnet}.2/24", "dev", veth_ctrl),
                *((("-n", ns, "link", "set", dev, "up"), ("-n", ns, "link", "set", "lo", "up"),
                   ("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev))  # discovery multicast on the veth only
                  for ns, dev in ((ns_plant, veth_plant), (ns_ctrl, veth_ctrl))),
            ):
                steps = step if isinstance(step[0], tuple) else (step,)
                for args in steps:
                    done = _ip(*args)  # type: ignore[arg-type]
                    if done.returncode != 0:
                        pytest.skip(f"cannot set up network namespaces (ip {' '.join(args)}: {done.stderr.strip()})")
            # Discovery on the namespaces' subnet (the veth), UDP only: nothing through shared memory.
            env = {**lease.env(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
            bag = tmp_path / "bag"
            with Graph(tmp_path, lease, env=env, prefix=("ip", "netns", "exec", ns_ctrl)) as g:
                g.start("recorder", {"output": str(bag), "expected_steps": plant.steps,
                                     "expected_clock": plant.steps // 10})
                g.start("controller", to_parameters(controller))
                g.start("plant", plant_values(plant, expected_subscribers=2, max_lead_steps=500, startup_timeout=30.0),
                        prefix=("ip", "netns", "exec", ns_plant))
                assert g.wait_exit("plant", timeout=90.0) == 0, g.log("plant")
                assert g.wait_exit("recorder") == 0, g.log("recorder")
            stats = _ip("-n", ns_plant, "-s", "link", "show", veth_plant).stdout
        finally:
            _ip("netns", "del", ns_plant)
            _ip("netns", "del", ns_ctrl)
        assert ns_plant not in _ip("netns", "list").stdout
    # The traffic went over the veth pair: thousands of packets for 1000 lockstep steps.
    rx_tx = [int(line.split()[1]) for line in stats.splitlines()[3:6:2]]
    assert min(rx_tx) > 1000, stats
    _assert_same(read_run(bag), run_inprocess(plant, controller))
