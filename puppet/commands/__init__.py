"""One module per `puppet` subcommand.

Each module defines ``NAME`` (the subcommand), ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``. `puppet.cli` discovers them, so adding a command never touches
another command's file.
"""
