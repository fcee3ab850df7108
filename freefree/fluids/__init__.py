"""Liquid with a free surface in a closed tank, in a gravity field g along -z (docs/method.md section 7).

Couplings: (1) a rigid tank on one structural grid (:func:`rigid_tank_liquid`, derived first, in
:mod:`~freefree.fluids.liquid`); (2) a tank whose wall moves with the cross-sections of a beam along z
(:func:`beam_tank_liquid`, see "Coupling (2)" in :mod:`~freefree.fluids.beam_tank`); (3) a tank whose wetted
walls are nodes of a structural mesh (:func:`wall_mesh_liquid`, :mod:`~freefree.fluids.wall_mesh`).

Modules, each importing only those above it:

- :mod:`~freefree.fluids.elements`: input checks, meshes, trilinear potential-flow elements, rigid-motion
  columns and the rotation gravity stiffness;
- :mod:`~freefree.fluids.liquid`: :class:`LiquidModel`, the shared potential-flow steps and coupling (1),
  the rigid tank;
- :mod:`~freefree.fluids.beam_tank`: coupling (2), the tank on a beam's cross-sections;
- :mod:`~freefree.fluids.wall_mesh`: coupling (3), the tank on a structural wall mesh;
- :mod:`~freefree.fluids.merging`: the ERD-form stiffness, :func:`merge` into a structural model and the
  rigid tank's wall mass.
"""
from .beam_tank import BeamLiquidModel, BeamSpan, beam_tank_liquid, section_gravity_stiffness
from .elements import box_mesh_lines, rigid_columns, rotation_gravity_stiffness
from .liquid import LiquidModel, rigid_tank_liquid
from .merging import MergedModel, erd_form_stiffness, merge, rigid_tank
from .wall_mesh import WallMeshLiquidModel, liquid_wall_points, wall_mesh_liquid

__all__ = ["LiquidModel", "rigid_tank_liquid", "merge", "WallMeshLiquidModel", "wall_mesh_liquid", "box_mesh_lines", "liquid_wall_points", "erd_form_stiffness", "MergedModel", "rigid_tank",
           "rotation_gravity_stiffness", "rigid_columns", "BeamSpan", "BeamLiquidModel", "beam_tank_liquid",
           "section_gravity_stiffness"]
