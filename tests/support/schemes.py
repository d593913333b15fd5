"""Case overrides that pin a coupled case's scheme and the fluid's interface condition, for tests that are about
one of them whatever the shipped case's default (the gate's is explicit with the Robin interface)."""
IMPLICIT = ('coupling.scheme="implicit"', 'coupling.interface="dirichlet"')
EXPLICIT_DIRICHLET = ('coupling.scheme="explicit"', 'coupling.interface="dirichlet"')
EXPLICIT_ROBIN = ('coupling.scheme="explicit"', 'coupling.interface="robin"')
