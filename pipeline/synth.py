"""Placeholder; the synth stage helper replaces this file."""


def register(app) -> None:
    pass
