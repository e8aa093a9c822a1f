"""A person at the controls: ``avoid fly`` (fly.py: keyboard, window or gamepad front ends), the front
ends themselves (front_ends.py), and the gamepad's mapping and its calibration (gamepad.py)."""
