"""What a model builder returns: matrices in absolute coordinates plus the DOF table."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..dofsets import DofTable
from ..formats.drawing import Drawing


@dataclass
class StructuralModel:
    """A structural model in absolute coordinates, n-set ordered as ``dofs``.

    ``geometric_stiffness`` holds K^g per prestress case (keys such as ``"dead"``, ``"follower"``);
    ``follower_correction`` is K^cor (may be nonsymmetric), to be added with ``geometric_stiffness["follower"]``.
    """

    dofs: DofTable
    mass: sp.csr_matrix
    stiffness: sp.csr_matrix
    geometric_stiffness: dict[str, sp.csr_matrix] = field(default_factory=dict)
    follower_correction: sp.csr_matrix | None = None
    description: str = ""
    drawing: Drawing | None = None           # the elements as grid ids, for viewers


def assemble_chain(blocks: list[np.ndarray], dof_per_node: int, n_dof: int) -> sp.csr_matrix:
    """Assemble element matrices of a chain of 2-node elements (element e joins nodes e and e+1, each with
    ``dof_per_node`` consecutive DOF) into a sparse n_dof x n_dof matrix; stored zeros are dropped."""
    size = 2 * dof_per_node
    rows, cols, vals = [], [], []
    for e, ke in enumerate(blocks):
        idx = np.arange(dof_per_node * e, dof_per_node * e + size)
        rows.append(np.repeat(idx, size))
        cols.append(np.tile(idx, size))
        vals.append(np.asarray(ke).reshape(-1))
    a = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n_dof, n_dof))
    a.eliminate_zeros()
    return a
