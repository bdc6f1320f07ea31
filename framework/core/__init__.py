"""The framework's core: the plugin contracts, the registry, the data contracts and the
experiment config, importing nothing of stiffcast above them (checked by ``lint-imports``).

* plugin contracts — :mod:`framework.core.controller` (``Controller``, ``RobotState``,
  ``CartesianReference``, ``ControllerDiagnostics``), :mod:`framework.core.stiffness_source`
  (``StiffnessSource``, ``SourceContext``), :mod:`framework.core.pose_backend`
  (``PoseBackend``, ``Frame``); :mod:`framework.core.registry` finds every plugin, built-in
  or not, through its entry-point group;
* data contracts — :mod:`framework.core.keypoint_tracks` (the tracks file),
  :mod:`framework.core.npz_io`, :mod:`framework.core.metrics_keys`;
* the experiment config (:mod:`framework.core.config`), errors and exit codes
  (:mod:`framework.core.errors`), input bounds (:mod:`framework.core.input_limits`).
"""
