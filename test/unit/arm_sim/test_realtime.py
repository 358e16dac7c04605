"""The ROS-free parts of the hardware-facing mode: free-running plant, safety checks, TDE in time."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from arm_controller.controllers import registry
from arm_controller.controllers.blocks.tde import TimeDelayEstimator
from arm_controller.controllers.registry import make_controller
from arm_controller.safety import EffortLimiter, RateLimitedLog, Refusals, check_command
from arm_controller.trajectories import make_reference
from arm_sim.plant import ArmPlant, PlantConfig
from arm_sim.realtime import FreeRunningPlant, SensorModel

MS = 1_000_000
DT_NS = 100_000  # 1e-4 s
T0 = 5_000 * MS  # an arbitrary monotonic start


def quiet_config(**changes: object) -> PlantConfig:
    """No noise, no backlash: the applied torque is the command."""
    return dataclasses.replace(PlantConfig(), enable_disturbance=False, enable_backlash=False, **changes)


def free(safe_action: str = "zero", timeout_ms: int = 50, **sensor: object) -> FreeRunningPlant:
    plant = FreeRunningPlant(ArmPlant(quiet_config()), SensorModel(period_ns=MS, **sensor),  # type: ignore[arg-type]
                             watchdog_timeout_ns=timeout_ms * MS, safe_action=safe_action, brake_damping=(4.0, 2.0))
    plant.start(T0)
    return plant


# -- free-running plant ------------------------------------------------------------------------------


def test_integrates_against_the_clock_with_zero_order_hold() -> None:
    fr = free()
    reference = ArmPlant(quiet_config())
    fr.command((0.5, -0.25), T0 + 3 * DT_NS + 10)  # arrives during step 3: held from step 3 on
    assert fr.plant.step_index == 3
    fr.advance(T0 + 10 * MS + 1)  # a late timer: the plant catches up in one batch
    assert fr.plant.step_index == 100
    for k in range(100):
        reference.step((0.0, 0.0) if k < 3 else (0.5, -0.25))
    assert fr.plant.state == reference.state  # bit-identical: same steps, same torques


def test_watchdog_applies_zero_torque_from_the_timeout_step_and_recovers() -> None:
    fr = free("zero", timeout_ms=5)
    fr.command((1.0, 1.0), T0)
    fr.advance(T0 + 20 * MS)
    (trip,) = fr.take_events()
    assert trip.kind == "trip" and trip.step == 50 and trip.silence_ns == 5 * MS  # exactly at the timeout
    assert fr.tripped and fr.safe_steps == 150
    assert fr.plant.applied == (0.0, 0.0)
    fr.command((0.2, 0.1), T0 + 20 * MS)
    (recover,) = fr.take_events()
    assert recover.kind == "recover" and not fr.tripped and recover.step == 200
    fr.advance(T0 + 21 * MS)
    assert fr.plant.applied == (0.2, 0.1)


def test_watchdog_brake_damps_the_motion() -> None:
    fr = free("brake", timeout_ms=1)
    fr.plant.reset(velocity=(2.0, -3.0))
    fr.advance(T0 + 1 * MS + DT_NS)  # one step after the timeout: the brake acts
    _, _, v1, v2 = fr.plant.state
    fr.advance(T0 + 1 * MS + 2 * DT_NS)
    a1, a2 = fr.plant.applied
    assert (a1, a2) == (-4.0 * v1, -2.0 * v2)


def test_brake_is_limited_too() -> None:
    limiter = EffortLimiter((0.5, 0.0))
    fr = FreeRunningPlant(ArmPlant(quiet_config()), SensorModel(period_ns=MS), watchdog_timeout_ns=MS,
                          safe_action="brake", brake_damping=(100.0, 1.0), limit=limiter)
    fr.start(T0)
    fr.plant.reset(velocity=(2.0, -3.0))
    fr.advance(T0 + 2 * MS)
    assert fr.plant.applied[0] == -0.5 and limiter.clamped > 0


def test_end_step_caps_the_integration() -> None:
    fr = FreeRunningPlant(ArmPlant(quiet_config()), SensorModel(period_ns=MS), watchdog_timeout_ns=MS, end_step=7)
    fr.start(T0)
    fr.advance(T0 + 10 * MS)
    assert fr.plant.step_index == 7


def test_sensor_quantises_drops_and_jitters() -> None:
    fr = free(position_resolution=1e-3, velocity_resolution=0.01, drop_probability=0.3, jitter_ns=400_000, seed=3)
    fr.plant.reset(position=(0.12345, -0.5432), velocity=(0.333, 0.0))
    samples = [fr.sample(T0 + k * MS) for k in range(1, 200)]
    kept = [s for s in samples if s is not None]
    assert 0.15 < 1 - len(kept) / len(samples) < 0.45 and fr.dropped == len(samples) - len(kept)
    for s in kept:
        for x in s.position:
            assert abs(x / 1e-3 - round(x / 1e-3)) < 1e-6
        for x in s.velocity:
            assert abs(x / 0.01 - round(x / 0.01)) < 1e-6
    # Sampling instants jitter within [tick - 0.4 ms, tick]: 1 ms +- 0.4 ms between samples.
    steps = [s.step for s in kept]
    gaps = {b - a for a, b in itertools.pairwise(steps)}
    assert len(gaps) > 3 and min(gaps) >= 6


def test_bad_sensor_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="jitter"):
        FreeRunningPlant(ArmPlant(quiet_config()), SensorModel(period_ns=MS, jitter_ns=MS), watchdog_timeout_ns=MS)
    with pytest.raises(ValueError, match="safe_action"):
        FreeRunningPlant(ArmPlant(quiet_config()), SensorModel(period_ns=MS), watchdog_timeout_ns=MS,
                         safe_action="hold")


# -- safety -------------------------------------------------------------------------------------------


def test_effort_limiter_clamps_and_counts() -> None:
    limiter = EffortLimiter((2.0, 0.0))
    assert limiter((1.0, 99.0)) == ((1.0, 99.0), False)  # 0: no limit on joint 2
    assert limiter((-3.0, 5.0)) == ((-2.0, 5.0), True)
    assert limiter((2.5, 0.0)) == ((2.0, 0.0), True)
    assert limiter.clamped == 2
    off = EffortLimiter((0.0, 0.0))
    assert not off.active and off((1e9, -1e9)) == ((1e9, -1e9), False)
    with pytest.raises(ValueError):
        EffortLimiter((math.inf, 1.0))


@pytest.mark.parametrize(
    ("names", "effort", "reason"),
    [
        ((), (1.0,), "wrong_length"),
        ((), (1.0, 2.0, 3.0), "wrong_length"),
        (("joint1",), (1.0, 2.0), "wrong_length"),
        (("joint1", "jointX"), (1.0, 2.0), "unknown_joint"),
        (("joint1", "joint1"), (1.0, 2.0), "unknown_joint"),
        ((), (math.nan, 2.0), "non_finite"),
        ((), (1.0, -math.inf), "non_finite"),
    ],
)
def test_check_command_refuses(names, effort, reason) -> None:
    assert check_command(names, effort, ("joint1", "joint2"))[0] == reason


def test_check_command_reorders_by_name() -> None:
    assert check_command(("joint2", "joint1"), (1.0, 2.0), ("joint1", "joint2")) == (None, (2.0, 1.0))
    assert check_command((), (1.0, 2.0), ("joint1", "joint2")) == (None, (1.0, 2.0))


def test_check_command_in_order_takes_the_same_checks() -> None:
    """Names already in the joints' order skip the reordering, not the checks."""
    joints = ("joint1", "joint2")
    assert check_command(joints, (1.0, 2.0), joints) == (None, (1.0, 2.0))
    assert check_command(["joint1", "joint2"], (1.0, 2.0), joints) == (None, (1.0, 2.0))
    assert check_command(joints, (1.0, math.nan), joints)[0] == "non_finite"
    assert check_command(("joint1", "joint1"), (1.0, 2.0), ("joint1", "joint1"))[0] == "unknown_joint"


def test_refusals_and_rate_limited_log() -> None:
    refusals = Refusals()
    for reason in ("stale", "stale", "future"):
        refusals.add(reason)
    assert refusals.total == 3 and refusals.counts == {"stale": 2, "future": 1}
    with pytest.raises(KeyError):
        refusals.add("nosuch")
    now = [0.0]
    lines: list[str] = []
    log = RateLimitedLog(lines.append, 1.0, clock=lambda: now[0])
    for i in range(10):
        now[0] = i * 0.25  # 4 per second
        log("a", f"a{i}")
        log("b", f"b{i}")
    assert [x.split(" ")[0] for x in lines] == ["a0", "b0", "a4", "b4", "a8", "b8"]
    assert "3 more like it" in lines[2]


# -- TDE with the delay in time -----------------------------------------------------------------------


def _drive(tde: TimeDelayEstimator, stamps: list[int]) -> list[tuple[float, float]]:
    out = []
    for k, t in enumerate(stamps):
        out.append(tde.estimate(None if k == 0 else (1000.0 + k, -2000.0 - 3.0 * k), t))
        tde.record((0.5 * k * k, 7.0 * k - 0.25))
    return out


@pytest.mark.parametrize("delay", [1, 3])
@pytest.mark.parametrize("alignment", ["central", "backward"])
def test_delay_in_time_equals_delay_in_samples_on_regular_stamps(delay: int, alignment: str) -> None:
    stamps = [k * DT_NS for k in range(40)]
    samples = _drive(TimeDelayEstimator(delay, alignment), stamps)
    timed = _drive(TimeDelayEstimator(1, alignment, delay_time=delay * 1e-4), stamps)
    assert samples == timed


def test_delay_in_time_skips_late_and_missing_samples() -> None:
    # Samples at 0, 1, 2, (3 missing), 4, 5 ms; L = 1 ms: at 4 ms the newest at or before 3 ms is 2 ms.
    tde = TimeDelayEstimator(1, "backward", delay_time=1e-3)
    stamps = [0, 1, 2, 4, 5]
    out = {}
    for t in stamps:
        out[t] = tde.estimate((10.0 * t, 0.0), t * MS)
        tde.record((float(t), 0.0))
    assert out[4] == (20.0 - 2.0, 0.0)  # a and g of the 2 ms sample
    assert out[5] == (40.0 - 4.0, 0.0)


def test_delay_in_time_refuses_stale_history() -> None:
    tde = TimeDelayEstimator(1, "backward")
    tde.use_delay_time(1e-3, max_age=2e-3)
    for t in (0, 1):
        tde.estimate((1.0, 1.0), t * MS)
        tde.record((0.0, 0.0))
    assert tde.estimate((1.0, 1.0), 10 * MS) == (0.0, 0.0)  # the newest usable sample is 9 ms old
    with pytest.raises(ValueError, match="stamp"):
        tde.estimate((1.0, 1.0))


@pytest.mark.parametrize("ctype", ["nftsmc_tde", "nftsmc_arbnn"])
def test_controller_with_delay_time_equals_delay_samples(ctype: str) -> None:
    """The law with tde_delay_time = L dt gives the lockstep law's commands bit for bit."""
    config = dataclasses.replace(registry.config_class(ctype)(), tde_delay=2)
    a, b = make_controller(config), make_controller(config)
    assert b.use_delay_time(2e-4, 0.0)  # the law's hook (0: no sample age limit)
    reference = make_reference(config.trajectory)
    for k in range(300):
        t = k * DT_NS
        q = (0.01 * math.sin(k / 30), 0.02 * math.cos(k / 20))
        ref = reference.sample(t * 1e-9)
        assert a.step(t, q, ref) == b.step(t, q, ref), k


def test_command_latency_percentiles_and_late_count() -> None:
    """Nearest-rank percentiles of the ages, and late = ages above one sample period."""
    from arm_sim.realtime import CommandLatency

    lat = CommandLatency(period_ns=1_000_000)
    assert all(math.isnan(v) for v in lat.summary().values())
    for k in range(1, 1001):  # 0.01 ms ... 10 ms
        lat.add(k * 10_000)
    s = lat.summary()
    assert s["latency_median_ms"] == 5.0
    assert s["latency_p99_ms"] == 9.9
    assert s["latency_p999_ms"] == 9.99
    assert s["latency_max_ms"] == 10.0
    assert lat.late == 900  # 1.01 ms and above
