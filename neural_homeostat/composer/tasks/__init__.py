"""Composer tasks of the project, and :func:`load` to build them by name."""
