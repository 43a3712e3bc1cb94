"""Shape of the glued bottom lattice of a bed (pure Python: read by the scene validation and by bed.py)."""
import math


def glued_layer_shape(length: float, width: float, dims: str) -> tuple[int, int]:
    """(n_x, n_y) of the glued bottom lattice of ``bed.glued_layer`` (n_y = 1 in quasi2d); lengths in d.

    One glued grain per d along x (and along y in 3d), at least 3 along x and 2 across.
    """
    n_x = max(3, int(math.floor(length)))
    n_y = 1 if dims == "quasi2d" else max(2, int(math.floor(width)))
    return n_x, n_y
