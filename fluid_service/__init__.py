"""Incompressible SPH fluid (projection method). Not implemented yet: a scene with a fluid is rejected by the case loader."""
