"""The error a user's bad input raises, without JAX (the command line imports it first)."""


class UserError(Exception):
    """Bad input from a user: the CLI prints the message on one line and exits 2."""
