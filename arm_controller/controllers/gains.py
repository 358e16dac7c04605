"""Switching gains from the paper's stability conditions (used by ``arm-gains``, :mod:`arm_controller.cli.gains`)."""

from __future__ import annotations

from arm_controller.trajectories import TRAJECTORIES, make_reference
from arm_sim.dynamics import solve2
from arm_sim.friction import friction
from arm_sim.params import ConfigError
from arm_sim.plant import P_COULOMB, P_VISCOUS, ArmPlant, PlantConfig

PROG = "arm-gains"

Pair = tuple[float, float]


def stability_bounds(plant: PlantConfig, trajectory: str, delay: int = 1, samples: int = 20001) -> dict[str, Pair]:
    """Bounds eta (|Delta + N|), rho (|eps|) and varphi (|Delta N|) per joint [rad/s^2] (the paper's arm)."""
    if plant.model_urdf:
        raise ConfigError("model_urdf", f"got {plant.model_urdf!r}; {PROG} bounds the paper's two-link arm "
                                        "(model_urdf empty) only")
    true = ArmPlant(plant)
    nominal = plant.scaled(1.0)
    reference = make_reference(trajectory)
    b, qc = float(true.parameters[P_VISCOUS]), float(true.parameters[P_COULOMB])
    dist = true.disturbance.bound
    half_band = true.backlash.half_width
    duration = plant.duration
    h = delay * plant.dt
    eta = [0.0, 0.0]
    rho = [0.0, 0.0]
    varphi = [0.0, 0.0]

    def lumped_and_payload(t: float) -> tuple[Pair, Pair, Pair]:
        qd, vd, ad = reference.sample(t)
        m11, m12, m22, n1, n2 = nominal.terms(qd[0], qd[1], vd[0], vd[1])
        t11, t12, t22, tn1, tn2 = true.model.terms(qd[0], qd[1], vd[0], vd[1])
        up = true.payload.torque(t)
        u1 = t11 * ad[0] + t12 * ad[1] + tn1 + friction(vd[0], b, qc) + up[0]
        u2 = t12 * ad[0] + t22 * ad[1] + tn2 + friction(vd[1], b, qc) + up[1]
        lumped = solve2(m11, m12, m22, m11 * ad[0] + m12 * ad[1] + n1 - u1, m12 * ad[0] + m22 * ad[1] + n2 - u2)
        payload = solve2(m11, m12, m22, -up[0], -up[1])  # N = -M0^-1 Up
        det = m11 * m22 - m12 * m12
        rows = ((abs(m22) + abs(m12)) / det, (abs(m12) + abs(m11)) / det)  # |M0^-1| row sums
        return lumped, payload, rows

    for i in range(samples):
        t = duration * i / (samples - 1)
        lumped, payload, rows = lumped_and_payload(t)
        before, payload_before, _ = lumped_and_payload(max(0.0, t - h))
        for j in range(2):
            slack = rows[j] * max(dist)
            eta[j] = max(eta[j], abs(lumped[j]) + rows[j] * half_band + slack)
            rho[j] = max(rho[j], abs(lumped[j] - before[j]) + 2.0 * slack)
            varphi[j] = max(varphi[j], abs(payload[j] - payload_before[j]))
    return {"eta": (eta[0], eta[1]), "rho": (rho[0], rho[1]), "varphi": (varphi[0], varphi[1])}


def parse_trajectories(text: str) -> list[str]:
    """``--trajectories`` as names of references (ConfigError naming the allowed ones)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    allowed = ", ".join(TRAJECTORIES)
    for name in names:
        if name not in TRAJECTORIES:
            raise ConfigError("--trajectories", f"got {name!r}; expected a comma list of {allowed}")
    if not names:
        raise ConfigError("--trajectories", f"got an empty list; expected a comma list of {allowed}")
    return names
