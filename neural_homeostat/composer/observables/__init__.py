"""Composer observables."""
