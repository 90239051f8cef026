"""Evaluation of tracking results (paper §4): metric plug-ins, report tables, plots.

* :mod:`posetrack.evaluation.metrics`: the metric plug-ins (eq. 7 marker error, joint
  error, feature accuracy, vote share, Table 1 timing) and their array kernels.
* :mod:`posetrack.evaluation.report`: results paired with sequences, the report files,
  and the Fig. 3 extrema benchmark.
* :mod:`posetrack.evaluation.plots`: the figures, as PNG bytes.
"""
