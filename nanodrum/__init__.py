"""nanodrum — the physics core.

Theory of an AFM tip (parabolic, radius R_tip) indenting a pore-spanning lipid
membrane (pore radius R_pore) with tension sigma, bending rigidity kappa and tip
adhesion w (Norouzi, Mueller & Deserno 2006).  Scaled (dimensionless) quantities
follow the paper's symbols; SI conversion lives in :mod:`nanodrum.scaling` only.

This package imports numpy and scipy only: no I/O, no plotting.
"""

from .errors import NanodrumError, InputError, ConfigError

__version__ = "0.1.0"

__all__ = ["NanodrumError", "InputError", "ConfigError", "__version__"]
