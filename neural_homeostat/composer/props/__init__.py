"""Composer props."""
