"""One module per CLI subcommand: ``register(subparsers)`` adds its parser and sets
``run(args) -> exit code``. Modules import numpy and the library inside ``run`` only."""
