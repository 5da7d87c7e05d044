"""Designs with guarantees: the AFC's and PIAFC's estimated inertia (:mod:`mm_pin.design.afc_inertia`)."""

from mm_pin.design.afc_inertia import (
    CertifiedSet,
    InertiaDesign,
    InfeasibleDesignError,
    MassMatrixModel,
    afc_inertia,
    certified_set,
    design_inertia,
    design_piafc,
    estimator_radius,
    full_loop_ceiling,
    mass_matrix_model,
    piafc_certified_radius,
    piafc_estimator_matrix,
    piafc_inertia,
    piafc_lmis,
)

__all__ = [
    "CertifiedSet",
    "InertiaDesign",
    "InfeasibleDesignError",
    "MassMatrixModel",
    "afc_inertia",
    "certified_set",
    "design_inertia",
    "design_piafc",
    "estimator_radius",
    "full_loop_ceiling",
    "mass_matrix_model",
    "piafc_certified_radius",
    "piafc_estimator_matrix",
    "piafc_inertia",
    "piafc_lmis",
]
