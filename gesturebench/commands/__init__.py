"""CLI sub-commands. Each module exposes ``add_parser(subparsers)`` and sets ``func`` on its
parser to a handler ``(args) -> int`` (exit code). ``cli.py`` lists the modules."""

COMMAND_MODULES = ("plugins", "validate", "run", "report", "data", "extract", "cache",
                   "calibrate", "doctor")
