"""One module per ``python -m labkit`` command (see labkit/cli.py)."""
