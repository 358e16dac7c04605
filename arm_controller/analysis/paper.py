"""The paper's reported RMSE (Tables 2 and 3), in SI units, for side-by-side comparison."""

from __future__ import annotations

# Table 2 (periodic) is printed in 1e-4 rad, 1e-4 rad/s; Table 3 (aperiodic) in 1e-3.
TABLE_UNITS = {"periodic": 1e-4, "aperiodic": 1e-3}
TABLE_NUMBERS = {"periodic": 2, "aperiodic": 3}

# controller -> (joint 1 position, joint 1 velocity, joint 2 position, joint 2 velocity),
# in the tables' units, in the tables' column order.
_TABLE2 = {
    "pid": (282.0, 1143.0, 59.0, 730.0),
    "nftsmc": (15.0, 694.0, 65.0, 717.0),
    "nftsmc_tde": (2.716, 676.0, 3.892, 693.0),
    "nftsmc_arbnn": (0.080, 674.0, 0.214, 692.0),
}
_TABLE3 = {
    "pid": (26.6, 110.2, 6.4, 52.7),
    "nftsmc": (1.9, 81.1, 7.8, 54.3),
    "nftsmc_tde": (2.2, 107.9, 15.5, 56.8),
    "nftsmc_arbnn": (1.2, 82.6, 3.8, 53.8),
}

# The laws the paper compares, in its order (their labels come from their plugins).
PAPER_CONTROLLERS = tuple(_TABLE2)


def paper_rmse(trajectory: str, controller: str) -> dict[str, tuple[float, float]] | None:
    """The paper's RMSE in rad and rad/s: {"position": (j1, j2), "velocity": (j1, j2)}."""
    table = {"periodic": _TABLE2, "aperiodic": _TABLE3}.get(trajectory)
    if table is None or controller not in table:
        return None
    p1, v1, p2, v2 = table[controller]
    unit = TABLE_UNITS[trajectory]
    return {"position": (p1 * unit, p2 * unit), "velocity": (v1 * unit, v2 * unit)}
