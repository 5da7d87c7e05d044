"""Designs with guarantees: the AFC's and PIAFC's estimated inertia (:mod:`mm_pin.design.afc_inertia`).

The model of M_r over the joint box is :mod:`mm_pin.design.mass_model`, the semidefinite
programs :mod:`mm_pin.design.programs`, and the cells that certify a design over the whole
box (a grid, or branch and bound) :mod:`mm_pin.design.certificate`.
"""

from mm_pin.design.afc_inertia import (
    METHODS,
    CertifiedSet,
    InertiaDesign,
    InfeasibleDesignError,
    MassMatrixModel,
    afc_inertia,
    certified_gamma,
    certified_set,
    design_inertia,
    design_piafc,
    estimator_radius,
    full_loop_ceiling,
    grid_corners,
    joint_box,
    mass_matrix_model,
    piafc_certified_radius,
    piafc_estimator_matrix,
    piafc_inertia,
    piafc_lmis,
)
from mm_pin.design.certificate import CellPartition, branch_and_bound

__all__ = [
    "METHODS",
    "CellPartition",
    "CertifiedSet",
    "InertiaDesign",
    "InfeasibleDesignError",
    "MassMatrixModel",
    "afc_inertia",
    "branch_and_bound",
    "certified_gamma",
    "certified_set",
    "design_inertia",
    "design_piafc",
    "estimator_radius",
    "full_loop_ceiling",
    "grid_corners",
    "joint_box",
    "mass_matrix_model",
    "piafc_certified_radius",
    "piafc_estimator_matrix",
    "piafc_inertia",
    "piafc_lmis",
]
