"""Adapters to the field's tools (optional extras): Stable-Baselines3 and imitation (``sb3``)."""
