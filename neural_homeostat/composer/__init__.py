"""dm_control composer parts: walkers, arenas, props, tasks."""
