"""Identification of the Martins parameters χ of the platform from an excitation run.

The platform's velocity-input model (``mmvs_drake.robot.martins``) is linear
in χ = [θ1 … θ6], so χ follows from a record of ``v_ref`` and ``v = [u, ω]``
by linear least squares, as Martins et al. (2008) identified their Pioneers.
One module per concern:

- :mod:`~mmvs_drake.robot.identification.excitation`: the multisine
  excitation signals (numpy);
- :mod:`~mmvs_drake.robot.identification.least_squares`: the state-variable
  filter, the least squares and their Newey–West standard errors (numpy;
  docs/paper.md#identification);
- :mod:`~mmvs_drake.robot.identification.runs`: excitation runs on either
  robot plant (Drake);
- :mod:`~mmvs_drake.robot.identification.validation`: open-loop simulation of
  the identified model and its validation fit (scipy);
- :mod:`~mmvs_drake.robot.identification.command`: ``mmvs identify``, which
  identifies χ of a robot's multibody plant and writes it to ``--out``
  (default ``results/identify/``), or with ``--write-model`` to the file its
  description's ``plants.reduced.chi`` names (``models/mobile_manipulator_chi.yaml``
  for the paper's robot).

The public names of these modules are re-exported here.
"""

from mmvs_drake.robot.identification.command import (
    add_arguments,
    chi_identified_path,
    chi_yaml_text,
    default_out_path,
    identify,
    identify_from_args,
)
from mmvs_drake.robot.identification.excitation import (
    Excitation,
    ExcitationParams,
    excitation_signal,
)
from mmvs_drake.robot.identification.least_squares import (
    METHOD,
    PARAMETER_NAMES,
    U_ROW_PARAMETERS,
    W_ROW_PARAMETERS,
    IdentificationResult,
    identify_chi,
    regressor_from_signals,
    state_variable_filter,
)
from mmvs_drake.robot.identification.runs import (
    NOISE_SEED_OFFSET,
    ExcitationData,
    ExcitationSource,
    add_measurement_noise,
    run_excitation,
)
from mmvs_drake.robot.identification.validation import (
    ValidationMetrics,
    fit_percent,
    simulate_martins,
    validate_fit,
)

__all__ = [
    "METHOD",
    "NOISE_SEED_OFFSET",
    "PARAMETER_NAMES",
    "U_ROW_PARAMETERS",
    "W_ROW_PARAMETERS",
    "Excitation",
    "ExcitationData",
    "ExcitationParams",
    "ExcitationSource",
    "IdentificationResult",
    "ValidationMetrics",
    "add_arguments",
    "add_measurement_noise",
    "chi_identified_path",
    "chi_yaml_text",
    "default_out_path",
    "excitation_signal",
    "fit_percent",
    "identify",
    "identify_chi",
    "identify_from_args",
    "regressor_from_signals",
    "run_excitation",
    "simulate_martins",
    "state_variable_filter",
    "validate_fit",
]
