"""Corpus records and readers."""
