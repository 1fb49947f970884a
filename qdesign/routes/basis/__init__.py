"""Bases for Q, one family per module; each evaluates as plain arrays and realises exactly."""

from ._network import Basis, prefixed, stacked
from .fir import fir_basis
from .fixed import fixed_pole_basis, fixed_pole_basis_discrete, fixed_pole_basis_rolled
from .kautz import kautz_basis, kautz_basis_discrete
from .laguerre import laguerre_basis
from .poles import poles_basis

__all__ = ["Basis", "fir_basis", "fixed_pole_basis", "fixed_pole_basis_discrete",
           "fixed_pole_basis_rolled",
           "kautz_basis", "kautz_basis_discrete", "laguerre_basis", "poles_basis", "prefixed",
           "stacked"]
