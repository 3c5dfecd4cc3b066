"""Simulated hardware and world: emulated drives and Arduino behind the same interfaces as the real ones."""
