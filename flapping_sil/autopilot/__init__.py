"""Paparazzi-style pitch autopilot of the DelFly Nimble (pure numerics, no rclpy).

Blocks, each a parameter record + state array + ``@njit`` kernel (docs/autopilot.md):
:mod:`.reference` (second-order reference generator), :mod:`.pd` (parallel PD),
:mod:`.command_filter` (Butterworth command low-pass, float or Paparazzi integer variant),
:mod:`.estimator` (complementary-filter pitch estimate) and :mod:`.paparazzi`, the
composed 512 Hz loop with its YAML loader.

The RoboBee's wingbeat regulator (:mod:`.robobee_regulator`) is imported on its own:
``from flapping_sil.autopilot.robobee_regulator import WingbeatRegulator``.
"""

from flapping_sil.autopilot.command_filter import CommandFilterParams, filter_step
from flapping_sil.autopilot.command_filter import initial_state as filter_initial_state
from flapping_sil.autopilot.estimator import EstimatorParams, estimator_step
from flapping_sil.autopilot.estimator import initial_state as estimator_initial_state
from flapping_sil.autopilot.paparazzi import (
    AUTOPILOT_OUT_SIZE,
    AutopilotParams,
    autopilot_initial_state,
    autopilot_step,
    load_autopilot_params,
)
from flapping_sil.autopilot.pd import PDParams, pd_step
from flapping_sil.autopilot.pd import initial_state as pd_initial_state
from flapping_sil.autopilot.reference import ReferenceParams, reference_step
from flapping_sil.autopilot.reference import initial_state as reference_initial_state

__all__ = [
    "AUTOPILOT_OUT_SIZE", "AutopilotParams", "autopilot_initial_state", "autopilot_step",
    "load_autopilot_params", "ReferenceParams", "reference_initial_state", "reference_step",
    "PDParams", "pd_initial_state", "pd_step", "CommandFilterParams", "filter_initial_state",
    "filter_step", "EstimatorParams", "estimator_initial_state", "estimator_step",
]
