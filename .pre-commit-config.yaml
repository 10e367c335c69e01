# pre-commit hooks: `pip install pre-commit && pre-commit install` (in the set-up .venv, which has ruff and mypy
# from the test extra). Local hooks: they run the versions the project installs, and need no download.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --fix
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (the package)
        entry: mypy
        language: system
        pass_filenames: false
        types_or: [python, pyi]
