"""arm_controller.scheduling: SCHED_FIFO and CPU pinning of a node's threads, or one clear line.

What changes a scheduling policy runs in a child process: the test process keeps its own.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap

import pytest

from arm_controller import scheduling
from arm_controller.controllers.node_config import node_parameters
from arm_controller.scheduling import SchedulingConfig
from arm_sim.params import ConfigError, schema


def _child(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=60,
                          check=False)


def _fifo_allowed() -> bool:
    probe = _child("import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))")
    return probe.returncode == 0


def test_priority_and_cpu_take_every_thread_of_the_process() -> None:
    """The executor's thread and those already started (the middleware's) run FIFO on the CPU asked for."""
    if not _fifo_allowed():
        pytest.skip("this machine does not let a process use SCHED_FIFO (no CAP_SYS_NICE, rtprio limit 0)")
    cpu = max(os.sched_getaffinity(0))
    done = _child(f"""
        import os, threading
        from arm_controller import scheduling
        from arm_controller.scheduling import SchedulingConfig
        stop = threading.Event()
        other = threading.Thread(target=stop.wait)
        other.start()
        scheduling.apply(SchedulingConfig(thread_priority=7, cpu_affinity={cpu}))
        later = threading.Thread(target=stop.wait)
        later.start()
        for thread in (other, later):
            tid = thread.native_id
            print(os.sched_getscheduler(tid) == os.SCHED_FIFO, os.sched_getparam(tid).sched_priority,
                  sorted(os.sched_getaffinity(tid)))
        stop.set()
        print(scheduling.describe())
    """)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[:2] == [f"True 7 [{cpu}]"] * 2
    assert lines[2] == f"SCHED_FIFO 7, CPUs {cpu}"


def test_a_priority_the_process_may_not_use_is_one_line_naming_the_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.raises(ConfigError) as caught:
        scheduling.apply(SchedulingConfig(thread_priority=50))
    text = str(caught.value)
    assert text.startswith("parameter 'thread_priority': got 50; this process may not use SCHED_FIFO"), text
    assert "ulimit -r" in text and "thread_priority 0" in text and "\n" not in text


def test_a_cpu_the_process_cannot_use_is_refused_before_anything_changes() -> None:
    before = os.sched_getaffinity(0)
    with pytest.raises(ConfigError, match=r"parameter 'cpu_affinity': got 4096; this process may run on the CPUs"):
        scheduling.apply(SchedulingConfig(cpu_affinity=4096))
    assert os.sched_getaffinity(0) == before


@pytest.mark.parametrize(("name", "value", "allowed"), [
    ("thread_priority", 100, "[0, 99]"), ("thread_priority", -1, "[0, 99]"), ("cpu_affinity", -2, "[-1, inf)"),
])
def test_out_of_range_values_name_the_range(name: str, value: int, allowed: str) -> None:
    parameter = next(p for p in schema(SchedulingConfig) if p.name == name)
    with pytest.raises(ConfigError, match=rf"parameter '{name}': got {value}; expected an int in {re.escape(allowed)}"):
        parameter.check(value)


def test_the_defaults_change_nothing_and_a_law_cannot_shadow_them() -> None:
    before = (os.sched_getscheduler(0), os.sched_getaffinity(0))
    scheduling.apply(SchedulingConfig())
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0)) == before
    assert {"thread_priority", "cpu_affinity"} <= set(node_parameters())


def test_the_plant_node_runs_fifo_when_asked() -> None:
    """Through the node's parameters, in a child process (as the plant executable starts)."""
    if not _fifo_allowed():
        pytest.skip("this machine does not let a process use SCHED_FIFO (no CAP_SYS_NICE, rtprio limit 0)")
    done = _child("""
        import os
        import rclpy
        from rclpy.context import Context
        from rclpy.parameter import Parameter
        from arm_controller.engines.isolation import DomainLease, apply_to_current_process
        from arm_controller.nodes.plant_node import make_plant
        with DomainLease() as lease:
            apply_to_current_process(lease)
            context = Context()
            rclpy.init(context=context, domain_id=lease.domain_id)
            node = make_plant(context=context, start_parameter_services=False,
                              parameter_overrides=[Parameter("mode", value="realtime"),
                                                   Parameter("thread_priority", value=3)])
            print(os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority)
            node.destroy_node()
            context.try_shutdown()
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["True", "3"]
    assert "scheduling: SCHED_FIFO 3" in done.stderr
