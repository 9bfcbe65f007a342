"""What the service tells its operators: request ids, log lines, Prometheus metrics.

* :mod:`~roverpath.observability.context` — the request id and plan id of the work in hand
  (context variables), and the rules for a request id taken from a client.
* :mod:`~roverpath.observability.logs` — logging for the API and the workers: readable lines, or
  one JSON object a line with ``ROVERPATH_LOG_FORMAT=json``, each with its request and plan id.
* :mod:`~roverpath.observability.metrics` — the API's request counters and latency histograms,
  and the figures every API process reads from the store at scrape time (plans by status, job
  durations by stage, queue length, live workers), so that any API process answers for all
  workers on all machines.
"""
