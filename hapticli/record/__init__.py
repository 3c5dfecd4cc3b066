"""Guarded tactile exploration: plans of approach rays and the recorder that drives the arm along them."""
