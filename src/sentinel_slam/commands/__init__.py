"""One module per `sentinel` subcommand: ``register(subparsers)`` and ``run(args)``."""
