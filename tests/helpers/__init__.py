"""Helpers the tests share: fixtures, oracles, corpora written on the fly, optional tools."""
