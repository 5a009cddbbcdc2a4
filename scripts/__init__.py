"""The user-facing commands. Run one as ``python scripts/NAME.py`` from a checkout or, installed, as its console
command (``pyproject.toml``'s ``[project.scripts]``); each module has ``main(argv)`` and ``cli(argv)``, the
latter with one-line errors and exit code 2 on bad input."""
