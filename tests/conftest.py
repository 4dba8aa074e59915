"""Shared fixtures. Tests use small simulated sequences (16 beams, a few seconds)."""
