# SPDX-License-Identifier: GPL-3.0-or-later
"""Transport grid: the elastic sparse ICP solve of paper §4.2. Uses no bpy.

The forward map f: [0, 1]² → [0, 1]² from material A to material B is the bilinear
interpolation of an N × N grid of vertices, fitted to the contour points P of A and Q of B
over T outer iterations (Gauthier et al. 2021, §4.2 eqs. (1)–(4)). The method — the energy,
the two weightings, the fold-free bounds along the morph path, the solver and its
coarse-to-fine schedule — is written once in ``docs/design/formulas.md`` ("Transport grid");
the grid's convention in its "Grid target convention".

Modules: :mod:`.settings` (the settings and result records, their check), :mod:`.solve` (the
outer iterations, both directions, the report), :mod:`.system` (the fixed parts of the linear
systems), :mod:`.linear_solver` (multigrid-preconditioned conjugate gradients),
:mod:`.neighbours` (exact k nearest neighbours of moving points), :mod:`.weighting` (the data
term's two weightings), :mod:`.distortion` (the distortion energy), :mod:`.fold_free` (steps
bounded along the α path), :mod:`.corners` (corner Jacobians, the fold-free relaxation),
:mod:`.inversion` (the inverse grid), :mod:`.grid_geometry` (the rest grid, f, triangles and
their Jacobians). Compiled twins ``*_jit.py`` beside them (``docs/design/compiled.md``).

References
----------
Gauthier, Thiery, Boubekeur: *MatMorpher: A Morphing Operator for SVBRDFs*,
EGSR 2021, §4.2, eqs. (1)–(4).
"""

from __future__ import annotations

from .corners import grid_jacobians
from .grid_geometry import evaluate_grid, identity_grid
from .inversion import invert_grid
from .settings import (BOUNDARIES, DIRECTIONS, ENERGIES, SOLVERS, WEIGHTINGS, Progress, TransportResult,
                       TransportSettings, check_settings)
from .solve import morph_quality, solve_transport, symmetric_registration, transport_between

__all__ = [
    "TransportSettings", "TransportResult", "solve_transport", "transport_between", "check_settings",
    "identity_grid", "evaluate_grid", "grid_jacobians", "invert_grid", "symmetric_registration",
    "morph_quality", "BOUNDARIES", "DIRECTIONS", "ENERGIES", "SOLVERS", "WEIGHTINGS", "Progress",
]
