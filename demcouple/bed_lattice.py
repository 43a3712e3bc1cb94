"""Shape of the glued bottom lattice of a bed (pure Python: read by the scene validation and by bed.py)."""
import math


def glued_layer_shape(length: float, width: float, dims: str) -> tuple[int, int]:
    """(n_x, n_y) of the glued bottom lattice of ``bed.glued_layer`` (n_y = 1 in quasi2d); lengths in d.

    One glued grain per d along x (and along y in 3d), at least 3 along x and 2 across.
    """
    n_x = max(3, int(math.floor(length)))
    n_y = 1 if dims == "quasi2d" else max(2, int(math.floor(width)))
    return n_x, n_y


def poured_lattice_shape(length: float, width: float, dims: str, polydispersity: float) -> tuple[int, int, float]:
    """(n_x, n_y, spacing [d]) of the loose lattice ``bed.poured_grains`` pours the mobile grains on: spacing
    1.15 d + the largest diameter's excess p, n_y = 1 in quasi2d."""
    spacing = 1.0 + polydispersity + 0.15
    n_x = max(1, int(math.floor(length / spacing)))
    n_y = 1 if dims == "quasi2d" else max(1, int(math.floor(width / spacing)))
    return n_x, n_y, spacing


def poured_lattice_top(length: float, width: float, dims: str, polydispersity: float, n_mobile: int) -> float:
    """Upper bound [d] of the highest grain top of the poured lattice (``bed.pour``, flat bed): the glued layer's
    top (<= d_max + 0.2), 0.7 d of gap, ceil(n_mobile/(n_x n_y)) - 1 spacings, the jitter 0.05 d, d_max/2."""
    n_x, n_y, spacing = poured_lattice_shape(length, width, dims, polydispersity)
    d_max = 1.0 + polydispersity
    layers = max(1, -(-int(n_mobile) // (n_x * n_y)))
    return d_max + 0.2 + 0.7 + (layers - 1) * spacing + 0.05 + 0.5 * d_max
