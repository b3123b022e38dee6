"""Simulation of the maglev plant."""

from maglev_description import target  # noqa: F401 -- before numba: the compiled code's target
