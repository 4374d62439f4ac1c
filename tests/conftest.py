"""Shared test set-up: ``support`` (independent helpers) is importable from every test."""
