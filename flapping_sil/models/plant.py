"""The plant interface every robot implements.

A plant is a set of numba kernels plus a little metadata, so the engine, the autopilot,
the sensors and the nodes can drive any robot without knowing its equations:

``evaluate(x, cmd, p, xdot, y)``
    state derivative ``xdot`` and the rigid-body outputs ``y`` (layout
    ``RIGID_BODY_OUTPUT_NAMES``, then robot-specific extras) for state ``x``, actuator
    command ``cmd`` and parameter vector ``p``;
``mix(pitch_cmd, thrust_cmd, cmd)``
    the robot's mixer from the autopilot's generic pitch/thrust commands to its
    actuator command vector (the Paparazzi "motor mixing" stage).

``step(x, cmd, p, period, n_sub, work, y_scratch)`` and ``flow(x, cmd, p, step, n_steps,
work, y_scratch, record_every, states)`` (optional)
    the robot's own compiled RK4 loops (one control period; a fixed-step flight at a
    constant command), for robots outside the batch engine's dispatch.

The batch engine's compiled loop reaches its robots' kernels through
:mod:`flapping_sil.models.kernels`, which dispatches on the plant's ``kind`` (one of the
``PLANT_*`` ids below): plain module-level functions, so numba caches every compiled loop
on disk instead of recompiling it in each process. A new robot adds its id here, and
either its branch there (flown by the Paparazzi closed loop) or its own ``step``/``flow``
loops (the wingbeat-resolved RoboBee).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np


# Index layout of the outputs every plant writes first into ``y`` (module constants so
# numba kernels can use them). Frames per flapping_sil.frames: world ENU, body FLU.
RIGID_BODY_OUTPUT_NAMES = (
    "pos_x", "pos_y", "pos_z",
    "roll", "pitch", "yaw",
    "vel_u", "vel_v", "vel_w",            # body-frame velocity
    "rate_p", "rate_q", "rate_r",          # body angular rate
    "force_x", "force_y", "force_z",       # specific force (non-gravitational / mass), body
    "flap_freq", "flap_phase",             # mean flapping frequency [Hz], stroke phase [rad]
)
(OUT_POS_X, OUT_POS_Y, OUT_POS_Z, OUT_ROLL, OUT_PITCH, OUT_YAW, OUT_VEL_U, OUT_VEL_V,
 OUT_VEL_W, OUT_RATE_P, OUT_RATE_Q, OUT_RATE_R, OUT_FORCE_X, OUT_FORCE_Y, OUT_FORCE_Z,
 OUT_FLAP_FREQ, OUT_FLAP_PHASE) = range(17)
N_RIGID_BODY_OUTPUTS = len(RIGID_BODY_OUTPUT_NAMES)

#: Robot ids (:data:`flapping_sil.models.kernels.KINDS`: those the batch engine flies).
PLANT_NIMBLE = 0
PLANT_ROBOBEE = 1
PLANT_FOURBAR = 2


@dataclass(frozen=True)
class PlantFaultEffects:
    """The plant faults in effect at one time (flapping_sil.engine.faults), robot-neutral:
    each propulsor's thrust factor (in the plant's ``propulsors`` order; empty: all 1),
    the attitude actuator's bandwidth factor and whether it is stuck, a CoM shift [m]."""

    thrust_gains: tuple[float, ...] = ()
    actuator_bandwidth: float = 1.0
    actuator_stuck: bool = False
    com_forward: float = 0.0
    com_down: float = 0.0


@dataclass(frozen=True)
class Plant:
    """A robot model: metadata, parameter vector and kernels (see module docstring)."""

    name: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    extra_output_names: tuple[str, ...]
    params: np.ndarray
    evaluate: Callable[..., Any]
    mix: Callable[..., Any]
    record: Any  # the parameter record the vector was made from (for reports)
    # PLANT_* id: which kernels the compiled loops call; -1: Python-level use only
    # (analysis of a plant that has no branch in flapping_sil.models.kernels)
    kind: int = -1
    # (lo, hi) per input: the actuator range the kernels clip a command to (empty: unbounded),
    # so a node can count and report commands outside it
    input_bounds: tuple[tuple[float, float], ...] = ()
    step: Callable[..., Any] | None = None
    flow: Callable[..., Any] | None = None
    # Faults (flapping_sil.engine.faults): the parameter vector with plant faults in effect
    # (None: the robot takes none), where the world wind (x, y, z) goes in that vector
    # (-1: not modelled), and the propulsors a thrust fault can name.
    fault_params: Callable[[PlantFaultEffects], np.ndarray] | None = None
    wind_columns: tuple[int, int, int] = (-1, -1, -1)
    propulsors: tuple[str, ...] = ()

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def n_input(self) -> int:
        return len(self.input_names)

    @property
    def n_output(self) -> int:
        return N_RIGID_BODY_OUTPUTS + len(self.extra_output_names)

    @property
    def output_names(self) -> tuple[str, ...]:
        return RIGID_BODY_OUTPUT_NAMES + self.extra_output_names

    def derivatives(self, x: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Convenience (not for hot loops): ``(xdot, y)`` at one state and command."""
        xdot = np.empty(self.n_state)
        y = np.empty(self.n_output)
        self.evaluate(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(cmd, dtype=float),
                      self.params, xdot, y)
        return xdot, y
