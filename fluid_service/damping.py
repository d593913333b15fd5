"""Velocity damping of the fluid (beyond the method): a = -rate * v, for a scene that is to relax to rest.

A hydrostatic benchmark asks for the static state; the peers that run it damp the water to reach it
(TrixiParticles.jl's hydrostatic water column: a source term a = -0.05 v; SPHinXsys: a random-choice pairwise
damping at a Reynolds number of 0.1), since a dynamic SPH model of water suddenly loaded on an elastic floor rings
on. Integrated exactly over a step (the velocity carried into the step scaled by exp(-rate dt)), so that any rate
is stable; it acts on the velocity alone, not on the forces of the step, so a fluid at rest keeps its hydrostatic
pressure. Built only for a scene that sets fluid.damping; the work it takes out is the fluid's own (its energy
falls), which the energy account shows.
"""
import math


class VelocityDamping:
    def __init__(self, rate: float):
        self.rate = float(rate)   # [1/s]

    def factor(self, dt: float) -> float:
        """What the velocity carried into a step of dt keeps."""
        return math.exp(-self.rate * dt)
