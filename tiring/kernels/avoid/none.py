"""No avoidance: F = u*."""
import taichi as ti

NEEDS_NEIGHBOURS = False


@ti.func
def avoid(state: ti.template(), s, i, u_star):
    return u_star
