"""Total-Lagrangian SPH elastic solid (plane strain), sub-cycled, with an API ready for partitioned coupling."""
