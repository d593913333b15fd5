"""FMI co-simulation packaging of the solid solver. Not implemented yet."""
