"""The sliding-mode laws' configs: NFTSMC, NFTSMC + TDE and the proposed law (paper Section 3.2, 4.1).

Each extends the one below it, so a parameter is declared once; all use the nominal
model (:class:`~arm_controller.controllers.base_config.ModelBasedConfig`). Defaults are
the paper's gains (Section 4.1). The switching gains the paper omits (eta, delta,
varphi, rho) are chosen from its stability conditions: see docs/modelling.md and
``arm-gains``. Per-joint fields hold one value per joint (``joint_names``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from arm_controller.controllers.base_config import ModelBasedConfig, controller_type_field
from arm_controller.controllers.blocks.tde import ALIGNMENTS
from arm_sim.params import ConfigError, Tune, param

_NONNEG = {"minimum": 0.0}
_POS = {"minimum": 0.0, "minimum_open": True}


@dataclass(frozen=True)
class SlidingModeConfig(ModelBasedConfig):
    """What the three sliding-mode laws share: the surface (Eq. 28) and the switching."""

    # Before a second sample, the sliding-mode laws assume the reference's velocity: with it
    # their periodic J1 velocity RMSE is 675e-4 rad/s (paper 674-694), with zero 828e-4. PID
    # keeps zero (its J1 cell: 864e-4 with zero, 664e-4 with the reference; paper 1143e-4).
    initial_velocity: str = field(
        default="reference",
        metadata=param(
            "Velocity assumed before a second sample exists (paper silent)",
            choices=("reference", "zero"), tune=Tune(default=False),
        ),
    )

    p: int = field(default=9, metadata=param("Surface exponent numerator p (odd, 1 < p/l < 2)", minimum=1))
    l: int = field(default=7, metadata=param("Surface exponent denominator l (odd)", minimum=1))
    alpha: float = field(default=1.5, metadata=param("Surface exponent alpha (> p/l)", **_POS))
    c1: tuple[float, ...] = field(default=(1120.0, 320.0), metadata=param("c1 = diag(...)", per_joint=True, **_POS))
    c2: tuple[float, ...] = field(default=(25.0, 15.0), metadata=param("c2 = diag(...)", per_joint=True, **_POS))
    delta: tuple[float, ...] = field(
        default=(0.1, 0.1), metadata=param("delta: reaching margin [rad/s^2] (Eqs. 32, 45)", per_joint=True,
                                           tune=Tune(1e-3, 10.0), **_NONNEG)
    )
    switching: str = field(
        default="sign",
        metadata=param("Switching function: sign (paper) or saturation sat(s/boundary_layer)",
                       choices=("sign", "saturation")),
    )
    boundary_layer: float = field(
        default=1e-3, metadata=param("Boundary layer of the saturation switching [s units]", **_POS)
    )

    @property
    def ratio(self) -> float:
        """p / l, the surface's exponent ratio."""
        return self.p / self.l

    def validate(self) -> None:
        """p and l odd, 1 < p/l < 2, alpha > p/l."""
        super().validate()
        if self.p % 2 == 0:
            raise ConfigError("p", f"got {self.p}; expected an odd integer")
        if self.l % 2 == 0:
            raise ConfigError("l", f"got {self.l}; expected an odd integer")
        if not 1.0 < self.ratio < 2.0:
            raise ConfigError("p", f"got p/l = {self.p}/{self.l}; expected 1 < p/l < 2")
        if not self.alpha > self.ratio:
            raise ConfigError("alpha", f"got {self.alpha}; expected alpha > p/l = {self.ratio:.4g}")

    def switching_gain(self) -> tuple[float, ...]:
        """k of the switching control u_r = -k sign(s)."""
        raise NotImplementedError


@dataclass(frozen=True)
class NFTSMCConfig(SlidingModeConfig):
    """NFTSMC, Eqs. 28-33: surface, equivalent control, switching gain k = eta + delta."""

    controller_type: str = controller_type_field("nftsmc")
    lumped_bound: tuple[float, ...] = field(
        default=(13.0, 30.0),
        metadata=param("eta: bound on |Delta + N| [rad/s^2] (Eq. 32)", per_joint=True,
                       tune=Tune(1e-2, 50.0, symbol="eta"), **_NONNEG),
    )

    def switching_gain(self) -> tuple[float, ...]:
        """k = eta + delta (Eq. 32)."""
        return tuple(e + d for e, d in zip(self.lumped_bound, self.delta, strict=True))


@dataclass(frozen=True)
class NFTSMCTDEConfig(SlidingModeConfig):
    """NFTSMC + TDE; the paper does not write this law out: Eq. 45 without varpi and N_hat."""

    controller_type: str = controller_type_field("nftsmc_tde")
    tde_delay: int = field(default=1, metadata=param("TDE delay L in samples (Eq. 40)", minimum=1, maximum=1000))
    tde_alignment: str = field(
        default="central", metadata=param("Which measured acceleration stands for a(t-L)", choices=ALIGNMENTS)
    )
    tde_error_bound: tuple[float, ...] = field(
        default=(4.1, 23.1), metadata=param("rho: bound on the TDE error |eps| [rad/s^2] (Eq. 44)", per_joint=True,
                                            tune=Tune(1e-2, 50.0, symbol="rho"), **_NONNEG)
    )

    def switching_gain(self) -> tuple[float, ...]:
        """k = delta + rho."""
        return tuple(d + r for d, r in zip(self.delta, self.tde_error_bound, strict=True))


@dataclass(frozen=True)
class ProposedConfig(NFTSMCTDEConfig):
    """NFTSMC + TDE + ARBNN, Eq. 45 with the adaptive law of Eq. 52."""

    controller_type: str = controller_type_field("nftsmc_arbnn")
    varpi: tuple[float, ...] = field(
        default=(1.0, 1.0), metadata=param("varpi = diag(...) (Eq. 45)", per_joint=True,
                                           tune=Tune(1e-2, 100.0, default=False), **_NONNEG)
    )
    nn_error_bound: tuple[float, ...] = field(
        default=(1e-4, 1e-3),
        metadata=param("varphi: bound on the NN error |Delta N| [rad/s^2] (Eq. 44)", per_joint=True,
                       tune=Tune(1e-6, 1.0, symbol="varphi"), **_NONNEG),
    )
    nn_inputs: str = field(
        default="state",
        metadata=param("NN input: state [q, q'] or error [e, e'] (paper silent)", choices=("state", "error")),
    )
    nn_centres: tuple[float, ...] = field(
        default=(-1.0, -0.5, 0.0, 0.5, 1.0),
        metadata=param("Centre levels; node j sits at level_j * (1,1,1,1) (paper silent)"),
    )
    nn_width: float = field(default=1.0, metadata=param("Gaussian width b (paper silent)",
                                                        tune=Tune(0.1, 10.0, default=False), **_POS))
    nn_learning_rate: float = field(default=1.0, metadata=param("Lambda = lambda I (paper: I)",
                                                                tune=Tune(1e-2, 100.0, default=False), **_NONNEG))
    nn_leakage: float = field(default=1.0, metadata=param("phi = phi I (paper: I)", **_NONNEG))
    enable_nn: bool = field(default=True, metadata=param("Use the ARBNN term (ablation switch)"))

    def validate(self) -> None:
        """At least one NN centre level."""
        super().validate()
        if not self.nn_centres:
            raise ConfigError("nn_centres", "got an empty list; expected at least one centre level")

    def switching_gain(self) -> tuple[float, ...]:
        """k = delta + varphi + rho (Eq. 45)."""
        return tuple(d + v + r for d, v, r in zip(self.delta, self.nn_error_bound, self.tde_error_bound, strict=True))

