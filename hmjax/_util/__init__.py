"""Plumbing below every layer: errors, atomic files, devices, array types,
worker processes."""
