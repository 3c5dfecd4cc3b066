"""Gaussian Process Implicit Surfaces: kernels with derivative blocks, the model (fit, predict)."""
