"""TorchRL environments around the homeostatic tasks."""
