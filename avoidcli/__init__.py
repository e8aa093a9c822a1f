"""avoid: teach a simulated drone to avoid obstacles with one camera, by imitating a pilot."""

__version__ = "0.1.0"

#: The paper's command labels: 0 left, 1 right, 2 straight.
CLASS_NAMES = ("left", "right", "straight")
LEFT, RIGHT, STRAIGHT = 0, 1, 2
