"""Frequency response of ERD systems: grids, damping, force excitation, modal and direct solves, outputs.

Notation of docs/method.md. The ERD system has the unknowns q = {x_r; x_m} (R + M of them); absolute motion is
recovered through T (x_c = 0):

    xbar_n = X_nr x_r + x_n,      Ftilde = T' F = {X'F; F_m}

A force at a c-set DOF enters only through X'F (its own row is deleted with x_c).

Equation of motion, harmonic q(t) = Re(q e^{i w t}) with w = 2 pi f:

    (K (1 + i g) - w^2 M + i w C) q = Ftilde                                    (1)

g: structural (hysteretic) damping, C: a viscous damping matrix in ERD form (T'C_abs T).

Modules, each importing only those above it:

- :mod:`~freefree.frf.grid`: frequency grids (ranges, values, clustering, chunks);
- :mod:`~freefree.frf.damping`: modal damping ratios, structural damping, viscous modal damping matrix;
- :mod:`~freefree.frf.excitation`: complex amplitudes and the ERD load Ftilde;
- :mod:`~freefree.frf.outputs`: DOF and OTM outputs and their recovery row map S;
- :mod:`~freefree.frf.direct`: the direct solve of (1) per frequency (bordered Schur, complex factors);
- :mod:`~freefree.frf.coupled`: the modal equations solved, uncoupled or coupled by a viscous C (reduced once to
  first-order form, or per frequency);
- :mod:`~freefree.frf.modal`: modal superposition, residual vectors, the bi-orthogonal nonsymmetric case;
- :mod:`~freefree.frf.results`: peaks, curves, comparison of cases, CSV, SVG, the result block.
"""
from .damping import modal_damping, modal_damping_matrix, split_bordered, structural_damping
from .direct import direct_frf, direct_response
from .excitation import complex_amplitude, erd_load, excitation_load
from .grid import DEFAULT_MAX_POINTS, TWO_PI, cluster_points, frequency_chunks, frequency_grid
from .modal import (BiorthogonalResponse, ModalBasis, ModalResponse, biorthogonal_response, modal_basis,
                    modal_response, residual_vectors)
from .outputs import QUANTITIES, Output, Recovery, dof_output, otm_output, quantity_factor, recovery
from .results import (MAX_PEAK_SHIFT, comparison, curve, curves_csv, frf_block, local_peaks, matched_peaks,
                      output_curves, plot_svg)

__all__ = ["frequency_grid", "cluster_points", "frequency_chunks", "modal_damping", "structural_damping",
           "modal_damping_matrix", "split_bordered", "complex_amplitude", "erd_load", "excitation_load",
           "Output", "dof_output", "otm_output", "Recovery", "recovery", "quantity_factor", "ModalBasis",
           "BiorthogonalResponse", "biorthogonal_response",
           "residual_vectors", "modal_basis", "ModalResponse", "modal_response", "direct_frf",
           "direct_response", "local_peaks", "matched_peaks", "curve", "output_curves", "comparison", "curves_csv", "plot_svg",
           "frf_block",
           "TWO_PI", "QUANTITIES", "DEFAULT_MAX_POINTS", "MAX_PEAK_SHIFT"]
