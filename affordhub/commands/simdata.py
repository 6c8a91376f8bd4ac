"""`affordhub simdata`: placeholder until its issue lands."""


def register(subparsers) -> None:
    """Placeholder registration (replaced by the real command)."""
