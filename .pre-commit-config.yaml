# Optional: `pip install pre-commit && pre-commit install` runs what `make lint` runs before each commit.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff
      - id: ruff-format
        args: [--check]
