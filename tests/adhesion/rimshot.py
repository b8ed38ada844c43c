"""Independent reference for the adhesion tests: one shot of the shape equations from the contact point by scipy's
DOP853 at rtol 1e-12, to the first crossing of rho = R_pore (or until |psi| reaches 3 pi/2)."""
import math

from scipy import integrate

from nanodrum.shape import rhs, contact_state

#: branch end labels that are physical (not an unresolved end of the tracer)
PHYSICAL_ENDS = {"origin", "pore_edge", "f_min", "f_max", "domain", "rim_crossing_switch", "closed_loop", "axis",
                 "max_arclength", "tether"}


def dop853_shot(u, f, sigma, w, pore):
    """(psi at the first crossing of rho = R_pore, the solve_ivp solution with its dense output), or (None, None)
    when the profile does not reach the rim."""
    y0 = contact_state(math.atan(math.exp(u)), f, sigma, w)

    def cross(s, y):
        return y[1] - pore

    cross.terminal = True
    cross.direction = 1

    def curl(s, y):
        return 1.5 * math.pi - abs(y[0])

    curl.terminal = True
    sol = integrate.solve_ivp(lambda s, y: rhs(y, f, sigma), (0.0, 6.0 * pore + 6.0), y0, method="DOP853",
                              rtol=1e-12, atol=1e-14, events=(cross, curl), dense_output=True)
    if not sol.t_events[0].size:
        return None, None
    return sol.y_events[0][0][0], sol
