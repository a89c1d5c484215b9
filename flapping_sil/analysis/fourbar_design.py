"""Link lengths for the four-bar robot's flapping linkage (Vejdani et al. §2).

The paper's design objective: at constant motor speed the wing's angular velocity over
the upstroke should mirror the downstroke's, J_design = ∫ (φ̇_US(φ) + φ̇_DS(φ))² dφ → min,
for the flapping amplitude the wings need (70° here, Table 1). The angles depend only on
the ratios of the links, so the ground link L4 fixes the scale and (L1, L2, L3) are
searched (SLSQP, the amplitude as an equality constraint) from a starting set. The paper
prints no link lengths; the starting set is a hand-made one with a 70.2° swing.

The objective alone has no interior optimum: the smaller the crank and rocker against the
coupler and ground, the nearer the swing comes to a sine in β and the smaller J_design.
The search is therefore bounded below by ``min_rocker`` × L4 (the wing gear's radius — a
fabrication choice, 0.2 by default) and keeps the transmission angle within
[``min_transmission_deg``, 180° − it].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from flapping_sil.models.fourbar_linkage import Linkage, LinkageError

__all__ = ["LinkageDesign", "STARTING_SET", "design_linkage"]

#: A hand-made set (mm): L1 4.6, L2 13.5, L3 8.0, L4 15: a 70.2° swing, nearly equal strokes.
STARTING_SET = Linkage(4.6e-3, 13.5e-3, 8.0e-3, 15e-3)


@dataclass(frozen=True)
class LinkageDesign:
    linkage: Linkage
    amplitude_deg: float
    asymmetry: float          # J_design at β̇ = 1 [rad³]
    start_asymmetry: float    # the starting set's
    transmission_deg: tuple[float, float]
    converged: bool
    message: str


def _linkage(z: np.ndarray, ground: float) -> Linkage | None:
    try:
        return Linkage(float(z[0]) * ground, float(z[1]) * ground, float(z[2]) * ground, ground)
    except LinkageError:
        return None


def design_linkage(amplitude_deg: float = 70.0, start: Linkage = STARTING_SET, min_rocker: float = 0.2,
                   min_transmission_deg: float = 40.0) -> LinkageDesign:
    """Minimise J_design at the given peak-to-peak amplitude (module docstring)."""
    if not 0.0 < amplitude_deg < 180.0:
        raise ValueError(f"amplitude must lie in (0, 180) degrees, got {amplitude_deg}")
    if not 0.0 < min_rocker < 3.0 or not 0.0 <= min_transmission_deg < 90.0:
        raise ValueError("min_rocker must lie in (0, 3) and min_transmission_deg in [0, 90)")
    ground = start.ground
    target = math.radians(amplitude_deg)
    z0 = np.array([start.crank, start.coupler, start.rocker]) / ground
    worst = 1e3

    def cost(z: np.ndarray) -> float:
        link = _linkage(z, ground)
        return worst if link is None else link.asymmetry()

    def swing(z: np.ndarray) -> float:
        link = _linkage(z, ground)
        return -1.0 if link is None else link.amplitude() - target

    margin = math.radians(min_transmission_deg)

    def transmission(z: np.ndarray) -> list[float]:
        link = _linkage(z, ground)
        if link is None:
            return [-1.0, -1.0]
        lo, hi = link.transmission_angles()
        return [lo - margin, math.pi - margin - hi]

    result = minimize(cost, z0, method="SLSQP",
                      constraints=[{"type": "eq", "fun": swing}, {"type": "ineq", "fun": transmission}],
                      bounds=[(0.05, 0.95), (0.2, 3.0), (min_rocker, 3.0)], options={"ftol": 1e-12, "maxiter": 300})
    best = _linkage(result.x, ground)
    if best is None:
        raise LinkageError(f"the search ended outside the crank-rockers ({result.message})")
    lo, hi = best.transmission_angles()
    return LinkageDesign(best, math.degrees(best.amplitude()), best.asymmetry(), start.asymmetry(),
                         (math.degrees(lo), math.degrees(hi)), bool(result.success), str(result.message))


def plot_strokes(linkages: dict[str, Linkage], path) -> None:
    """Fig. 2-3 style: φ(β) and the φ̇–φ curves of both strokes (β̇ = 1) per linkage."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    beta = np.linspace(0.0, 2.0 * math.pi, 721)
    for name, link in linkages.items():
        mid = 0.5 * sum(link.swing()[:2])
        line, = ax1.plot(np.degrees(beta), np.degrees(link.flap_angle(beta) - mid), label=name)
        phi_d, rate_d, phi_u, rate_u = link.strokes()
        ax2.plot(np.degrees(phi_d - mid), rate_d, color=line.get_color(), label=f"{name}: downstroke")
        ax2.plot(np.degrees(phi_u - mid), -rate_u, "--", color=line.get_color(), label=f"{name}: upstroke (−φ̇)")
    ax1.set_xlabel("crank angle β [°]")
    ax1.set_ylabel("flapping angle φ about mid-swing [°]")
    ax2.set_xlabel("flapping angle φ about mid-swing [°]")
    ax2.set_ylabel("φ̇ / β̇ (downstroke) and −φ̇ / β̇ (upstroke)")
    ax1.legend()
    ax2.legend(fontsize=8)
    fig.suptitle("Four-bar flapping linkage (Vejdani et al. Eq. 1-2, Fig. 3): equal curves = symmetric strokes")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
