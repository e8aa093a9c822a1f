"""avoid: teach a simulated drone to avoid obstacles with one camera, by imitating a pilot."""

__version__ = "0.1.0"

#: The paper's command labels: 0 left, 1 right, 2 straight.
CLASS_NAMES = ("left", "right", "straight")
LEFT, RIGHT, STRAIGHT = 0, 1, 2


ENV_ID = "avoid/Avoid-v0"


def _register_env() -> None:
    """``import avoidcli`` registers ``avoid/Avoid-v0`` with Gymnasium, by a lazy entry point (nothing of the
    simulator loads until an env is made), so ``gym.make`` and vector envs' worker processes find it."""
    import gymnasium  # a dependency; imported here so that importing avoidcli is what registers the env

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="avoidcli.sim.worldgen:make_env")


_register_env()
