"""Fixtures shared by the node tests: a leased ROS domain, and an rclpy context on one."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context

from arm_controller.engines.isolation import DomainLease, apply_to_current_process, restore_env


@pytest.fixture
def leased() -> Iterator[DomainLease]:
    """This process's environment on a leased domain while the test runs."""
    with DomainLease() as lease:
        previous = apply_to_current_process(lease)
        try:
            yield lease
        finally:
            restore_env(previous)


@pytest.fixture(scope="module")
def context() -> Iterator[Context]:
    """An rclpy context on a leased domain (LOCALHOST discovery) for a test module's nodes."""
    with DomainLease() as lease:
        ctx = Context()
        previous = apply_to_current_process(lease)
        try:
            rclpy.init(context=ctx, domain_id=lease.domain_id)
        finally:
            restore_env(previous)
        try:
            yield ctx
        finally:
            ctx.try_shutdown()
