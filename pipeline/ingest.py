"""Placeholder; the ingest stage helper replaces this file."""


def register(app) -> None:
    pass
