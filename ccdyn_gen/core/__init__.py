"""The ground floor of the runtime: what both the model (``model/``) and the backends
(``backends/``) need, and nothing above them: the flat parameter layout every backend shares
(``layout.py``), input checks (``validation.py``), the near-straight thresholds and warnings
(``conditioning.py``) and the chart conversions (``charts.py``). It imports only NumPy and
the generated kernels' metadata (docs/architecture.md)."""
