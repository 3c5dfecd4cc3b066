"""Scoring a reconstructed mesh against the true shape: surface, volume and planar-profile metrics."""
