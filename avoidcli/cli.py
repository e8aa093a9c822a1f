"""The `avoid` command: one thin subcommand per stage over that stage's ``run``, and the
experiments, human flight, data and tools around them, in help panels (avoidcli/commands/).

``avoid --help`` lists ``pipeline`` first: the one command that runs everything."""

from __future__ import annotations

from avoidcli.commands.common import app

# Each module registers its commands, and the help lists the panels in this order.
# isort: off
from avoidcli.commands import experiments  # noqa: F401, E402
from avoidcli.commands import stages  # noqa: F401, E402
from avoidcli.commands import human  # noqa: F401, E402
from avoidcli.commands import models  # noqa: F401, E402
from avoidcli.commands import tools  # noqa: F401, E402
from avoidcli.commands import viz  # noqa: F401, E402
# isort: on

__all__ = ["app"]

if __name__ == "__main__":  # pragma: no cover
    app()
