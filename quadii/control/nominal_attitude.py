"""Nominal attitude controller, eq. (32): sliding-surface law with nominal parameters only.

The comparison law of case 2 (section V): tau_bar = tau_bar_N of
:func:`quadii.control.attitude_law.nominal_part`, no disturbance observer, no adaptive bound
(the update is :func:`quadii.control.do_attitude.law_update` for LAW_NOMINAL).
"""

from __future__ import annotations

from quadii.control.attitude_law import LAW_NOMINAL, AttitudeLaw
from quadii.control.do_attitude import law_tau_bar


class NominalAttitudeController(AttitudeLaw):
    """tau_bar_N of eq. (32) with the nominal parameters and the gains Lambda, k_s."""

    name = "nominal"
    kind = LAW_NOMINAL
    _compiled = staticmethod(law_tau_bar)
