"""Composer walkers."""
