"""demcouple: coupled fluid-DEM simulation of sediment transport (Pähtz & Durán 2020 model).

Public facade: explicit re-exports only.
"""
__version__ = "0.1.0"

__all__ = ["__version__"]
