"""Joint friction, paper Section 2: viscous plus Coulomb, f = B q' + Qc sign(q').

sign(0) = 0 (the paper's Qc = 0 at q' = 0), so a joint at rest feels no Coulomb torque.
"""

from __future__ import annotations

from arm_sim.jit import jit


@jit
def friction(velocity: float, viscous: float, coulomb: float) -> float:
    """Friction torque on one joint [N m] opposing ``velocity`` [rad/s]."""
    if velocity > 0.0:
        return viscous * velocity + coulomb
    if velocity < 0.0:
        return viscous * velocity - coulomb
    return 0.0
