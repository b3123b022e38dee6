"""Simulation of the maglev plant."""
