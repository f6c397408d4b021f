"""Numeric and symbolic dynamics of the SSMM (Pinocchio and Pinocchio's CasADi algorithms)."""

from ssmm_pin.dynamics.cache import cache_root
from ssmm_pin.dynamics.symbolic import SymbolicDynamics, backend_name

__all__ = ["SymbolicDynamics", "backend_name", "cache_root"]
