"""Run the CLI as a module: `python -m dronevla_cli --help`."""

from dronevla_cli.cli import main

main()
