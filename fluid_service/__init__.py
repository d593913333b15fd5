"""Incompressible SPH fluid (projection method, METHOD sections 1-3).

Built and tested: the operators (operators.py), free-surface detection and classes (free_surface.py), the
pressure Poisson assembly and solvers (ppe.py), particle shifting (shifting.py) and the SPS eddy viscosity
(turbulence.py). The time step that combines them (solver.py) is work in progress and not yet reachable from
case files: a scene with a fluid is rejected by the case loader.
"""
