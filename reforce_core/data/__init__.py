"""Simulated hand–object interaction data: episode records, splits, storage, generation."""
