"""The simulator: the Gymnasium environment over PyBullet, and the pilots that fly it."""
