"""Controllers of the paper, as pure objects (no I/O; time is an argument).

* :class:`~quadii.control.ii_position.IIAdaptivePositionController`: I&I adaptive position law,
  eqs. (14)-(19) with errata 3-5 of docs/paper-as-implemented.md (ground side).
* :class:`~quadii.control.nominal_position.NominalPositionController`: eq. (47) (ground side).
* :class:`~quadii.control.setpoint.ThrustAttitudeMapper`: u -> collective, attitude (eq. 13), Omega_d.
* :class:`~quadii.control.do_attitude.DOAttitudeController`: DO-based robust adaptive attitude
  law, eqs. (29)-(36) (onboard, runs inside the simulated vehicle).
* :class:`~quadii.control.nominal_attitude.NominalAttitudeController`: eq. (32) (onboard).
"""
