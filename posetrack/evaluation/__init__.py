"""Evaluation of tracking results (paper §4): metric plug-ins, the report, plots.

* :mod:`posetrack.evaluation.metrics`: the metric plug-ins (eq. 7 marker error, joint
  error, feature accuracy, vote share, frames tracked, Table 1 timing), the typed values
  they return and their array kernels.
* :mod:`posetrack.evaluation.report`: results paired with sequences and scored
  (:func:`~posetrack.evaluation.report.evaluate`), the report files written.
* :mod:`posetrack.evaluation.schema`: the report as a typed object, and ``report.json``
  (its one writer and its one reader).
* :mod:`posetrack.evaluation.tables`: the CSV tables and the report's content (headline,
  tables, figures, appendix), built once for both documents.
* :mod:`posetrack.evaluation.document`: the content types, the table splitter (at most 8
  columns) and the Markdown writer (``report.md``).
* :mod:`posetrack.evaluation.html_report`: the same content as one self-contained
  ``report.html`` (figures embedded as PNG data URIs).
* :mod:`posetrack.evaluation.compare`: two reports compared (the CI gate).
* :mod:`posetrack.evaluation.plots`: the figures, as PNG bytes.

The data of Fig. 3 are measured by :func:`posetrack.tracking.extrema_bench.bench_extrema`.
"""
