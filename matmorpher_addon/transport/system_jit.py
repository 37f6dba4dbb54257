# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.system`: the data term's part of the normal matrix, scattered point by
point into the fixed sparsity pattern. Uses no bpy.

The same matrix as the NumPy path's sparse products up to the order of its sums
(``tests/engine/transport/test_system.py``). The rule for twins: ``docs/design/compiled.md``.
"""

from __future__ import annotations

from .. import jit

__all__ = ["scatter_point_products"]


@jit.kernel
def scatter_point_products(cell, ww, W, cell_slots, data):
    """Σ_i W_i A_iᵀA_i into the normal matrix's pattern data, in place: point i (in grid cell
    ``cell[i]``) adds W_i · w_a w_b (``ww[i]``, its 16 bilinear products) at the 16 slots of its cell
    (``cell_slots[cell[i]]``). One pass over the points instead of a (cells·16 × points) sparse
    product and a scatter (``system._Level``: building that matrix cost more than the products)."""
    for i in range(cell.shape[0]):
        c = cell[i]
        wi = W[i]
        for a in range(16):
            data[cell_slots[c, a]] += wi * ww[i, a]
