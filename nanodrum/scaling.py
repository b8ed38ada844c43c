"""Scaled (dimensionless) quantities and their conversion to and from SI — the only place.

The paper (Norouzi, Mueller & Deserno 2006) scales with the tip radius R_tip and
the bending rigidity kappa:

=====================  =====================================  ==========================
scaled symbol          definition                             SI quantity
=====================  =====================================  ==========================
``sigma``  (σ̃)         σ R_tip² / κ                           tension σ  [N/m]
``w``      (w̃)         2 w R_tip² / κ                         adhesion w [J/m²]
``f``      (f̃)         F R_tip / (π κ)                        force F    [N]
``h0``, ``rho``, ...   length / R_tip                         lengths    [m]
``energy`` (Ẽ)         E / (π κ)                              energy E   [J]
``K``      (K̃)         dF/dh0 · R_tip² / (π κ)               spring constant [N/m]
=====================  =====================================  ==========================

``lambda = sqrt(kappa/sigma)`` is the membrane's characteristic length; in
scaled units ``lambda / R_tip = 1 / sqrt(sigma_scaled)``.

Energies are in units of π κ everywhere in the core (the paper's convention for
Ẽ); :meth:`Scales.energy_to_kappa` and :meth:`Scales.energy_to_kT` give them in
units of κ and k_B T.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from .errors import check_nonnegative, check_positive, check_finite

__all__ = ["BOLTZMANN_J_PER_K", "Scales", "kappa_from_kT", "kappa_to_kT"]

#: Boltzmann constant, exact in the 2019 SI.
BOLTZMANN_J_PER_K = 1.380649e-23


def kappa_from_kT(kappa_kT: float, temperature_K: float = 298.15) -> float:
    """Bending rigidity in J from a value in units of k_B T at ``temperature_K``."""
    check_finite("kappa_kT", kappa_kT)
    check_positive("temperature_K", temperature_K)
    return kappa_kT * BOLTZMANN_J_PER_K * temperature_K


def kappa_to_kT(kappa_J: float, temperature_K: float = 298.15) -> float:
    """Bending rigidity in units of k_B T at ``temperature_K`` from a value in J."""
    check_finite("kappa_J", kappa_J)
    check_positive("temperature_K", temperature_K)
    return kappa_J / (BOLTZMANN_J_PER_K * temperature_K)


@dataclass(frozen=True)
class Scales:
    """The two scales of the problem: tip radius [m] and bending rigidity [J].

    All conversions between SI and the paper's scaled quantities go through an
    instance of this class.
    """

    tip_radius_m: float
    bending_rigidity_J: float

    def __post_init__(self):
        check_positive("tip_radius_m", self.tip_radius_m)
        check_positive("bending_rigidity_J", self.bending_rigidity_J)

    # -- units -------------------------------------------------------------------
    @property
    def force_unit_N(self) -> float:
        """F for f̃ = 1: π κ / R_tip."""
        return math.pi * self.bending_rigidity_J / self.tip_radius_m

    @property
    def energy_unit_J(self) -> float:
        """E for Ẽ = 1: π κ."""
        return math.pi * self.bending_rigidity_J

    @property
    def tension_unit_N_per_m(self) -> float:
        """σ for σ̃ = 1: κ / R_tip²."""
        return self.bending_rigidity_J / self.tip_radius_m**2

    @property
    def adhesion_unit_J_per_m2(self) -> float:
        """w for w̃ = 1: κ / (2 R_tip²)."""
        return self.bending_rigidity_J / (2.0 * self.tip_radius_m**2)

    @property
    def spring_constant_unit_N_per_m(self) -> float:
        """dF/dh0 for K̃ = 1: π κ / R_tip²."""
        return math.pi * self.bending_rigidity_J / self.tip_radius_m**2

    # -- to scaled ----------------------------------------------------------------
    def sigma(self, tension_N_per_m: float) -> float:
        return check_nonnegative("tension_N_per_m", tension_N_per_m) / self.tension_unit_N_per_m

    def w(self, adhesion_J_per_m2: float) -> float:
        return check_nonnegative("adhesion_J_per_m2", adhesion_J_per_m2) / self.adhesion_unit_J_per_m2

    def f(self, force_N: float) -> float:
        return check_finite("force_N", force_N) / self.force_unit_N

    def length(self, length_m: float) -> float:
        return check_finite("length_m", length_m) / self.tip_radius_m

    def energy(self, energy_J: float) -> float:
        return check_finite("energy_J", energy_J) / self.energy_unit_J

    def spring_constant(self, spring_constant_N_per_m: float) -> float:
        return check_finite("spring_constant_N_per_m", spring_constant_N_per_m) / self.spring_constant_unit_N_per_m

    # -- to SI -----------------------------------------------------------------------
    def tension_N_per_m(self, sigma: float) -> float:
        return check_nonnegative("sigma", sigma) * self.tension_unit_N_per_m

    def adhesion_J_per_m2(self, w: float) -> float:
        return check_nonnegative("w", w) * self.adhesion_unit_J_per_m2

    def force_N(self, f: float) -> float:
        return check_finite("f", f) * self.force_unit_N

    def length_m(self, length: float) -> float:
        return check_finite("length", length) * self.tip_radius_m

    def energy_J(self, energy: float) -> float:
        return check_finite("energy", energy) * self.energy_unit_J

    def spring_constant_N_per_m(self, K: float) -> float:
        return check_finite("K", K) * self.spring_constant_unit_N_per_m

    # -- energies in other units ---------------------------------------------------
    def energy_to_kappa(self, energy: float) -> float:
        """Scaled energy Ẽ (units of π κ) in units of κ."""
        return math.pi * check_finite("energy", energy)

    def energy_to_kT(self, energy: float, temperature_K: float = 298.15) -> float:
        """Scaled energy Ẽ (units of π κ) in units of k_B T."""
        check_positive("temperature_K", temperature_K)
        return self.energy_J(energy) / (BOLTZMANN_J_PER_K * temperature_K)

    # -- derived -------------------------------------------------------------------
    @staticmethod
    def lambda_over_tip(sigma: float) -> float:
        """λ / R_tip = 1/sqrt(σ̃) (infinite for σ̃ = 0)."""
        s = check_nonnegative("sigma", sigma)
        return math.inf if s == 0.0 else 1.0 / math.sqrt(s)
