"""No avoidance: F = u*."""
import taichi as ti

NEEDS_NEIGHBOURS = False


@ti.func
def avoid(sw: ti.template(), s, i, u_star):
    return u_star
