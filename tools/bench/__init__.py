"""Benchmarks (``swarmpose bench …``): each a typed options object and a function returning its JSON document."""
