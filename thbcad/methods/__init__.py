"""Parameterization methods (linear, nonlinear, indirect/BEM)."""
