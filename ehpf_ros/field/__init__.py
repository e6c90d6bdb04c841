"""Harmonic potential fields: the boundary value problem and Masoud's global field."""
