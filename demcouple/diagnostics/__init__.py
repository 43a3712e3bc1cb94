"""Diagnostics of a run: what is computed from the grains and the flow without changing them.

``dissipation``: every-step sums D^c, D^d of Eq. (2) and its residual; ``box_profiles``: on-the-fly box
profiles of the momentum balance; ``bed_surface``: z_r and M* from those profiles; ``steady_averages``:
blocked errors, steady-state detection and the hold rule.
"""
