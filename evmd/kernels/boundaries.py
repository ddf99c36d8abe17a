"""Box boundaries: minimum image on periodic axes, hard walls on the others."""


from .layout import UX
from ._jit import kernel


@kernel(inline=True)
def minimum_image(d, length, periodic):
    """Separation d along an axis of the given length, folded into [-L/2, L/2] if periodic.
    Positions stay within one cell of [0, L), so one fold is enough."""
    if periodic:
        h = 0.5 * length
        if d > h:
            d -= length
        elif d < -h:
            d += length
    return d


@kernel(inline=True)
def reflect(pf, i, axis, restitution):
    """Hard wall normal to ``axis`` (0: x, 1: z): u -> -restitution u. Returns |Delta u|."""
    u = pf[i, UX + axis]
    pf[i, UX + axis] = -restitution * u
    return (1.0 + restitution) * abs(u)
