"""Numeric and symbolic dynamics of the SSMM (Pinocchio and Pinocchio's CasADi algorithms)."""

from ssmm_pin.dynamics.symbolic import SymbolicDynamics, backend_name, cache_root

__all__ = ["SymbolicDynamics", "backend_name", "cache_root"]
