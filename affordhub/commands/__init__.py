"""Subcommands of the `affordhub` CLI. Each module exposes `register(subparsers)`."""
