"""Composer arenas."""
