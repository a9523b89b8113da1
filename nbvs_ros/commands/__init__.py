"""Sub-commands of the ``nbvs`` CLI (each module has ``register(subparsers)`` and ``run(args)``)."""
