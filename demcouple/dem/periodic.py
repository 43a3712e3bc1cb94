"""Periodic boundaries: the minimum-image law shared by the contact, neighbour and displacement kernels."""
from demcouple._jit import jit


@jit
def minimum_image(delta, period):
    """delta [d] wrapped into [-period/2, period/2]; unchanged when period <= 0 (not periodic)."""
    if period > 0.0:
        return delta - period * round(delta / period)
    return delta
