"""Designs with guarantees: the AFC's estimated inertia (:mod:`mm_pin.design.afc_inertia`)."""

from mm_pin.design.afc_inertia import (
    InertiaDesign,
    InfeasibleDesignError,
    MassMatrixModel,
    afc_inertia,
    design_inertia,
    estimator_radius,
    full_loop_ceiling,
    mass_matrix_model,
)

__all__ = [
    "InertiaDesign",
    "InfeasibleDesignError",
    "MassMatrixModel",
    "afc_inertia",
    "design_inertia",
    "estimator_radius",
    "full_loop_ceiling",
    "mass_matrix_model",
]
