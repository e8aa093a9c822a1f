"""The `avoid` commands, one module per help panel; ``avoidcli/cli.py`` assembles them."""
