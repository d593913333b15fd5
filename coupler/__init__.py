"""The coupler: runs a case by driving its participants (solid, fluid) through one small interface."""
