"""Placeholder; the sample stage helper replaces this file."""


def register(app) -> None:
    pass
