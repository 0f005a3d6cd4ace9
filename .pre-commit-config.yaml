# pre-commit hooks: ruff (lint + format) and mypy on the ROS-free packages, run from the project's
# own environment (tools/run: the .venv that tools/bootstrap.sh installs, with the pinned versions
# of tools/constraints.txt), so the hooks check exactly what `make lint` and the tests check.
# Install once: tools/run pre-commit install (pre-commit itself: pip install pre-commit).
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: tools/run ruff check --force-exclude
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: tools/run ruff format --check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (ROS-free packages, pyproject.toml [tool.mypy])
        entry: tools/run mypy
        language: system
        types: [python]
        pass_filenames: false
