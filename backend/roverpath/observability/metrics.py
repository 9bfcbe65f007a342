"""Prometheus metrics of the API (``GET /metrics``, text exposition format).

Each API process has its own registry (:class:`ApiMetrics`): its requests by route template,
method and status, and their latency. At every scrape it also reads the store's figures
(:mod:`roverpath.store.metrics`), which describe the whole service whichever API process
answers: plans by status reached, plans active now, job durations by stage, messages waiting in
the queue, live workers. Several API processes are several scrape targets; sum the request
series across them, take the store's series from any one.

Processes of one ``roverpath serve --workers N`` share a port, so a scrape reaches any one of
them: they run in prometheus_client's multiprocess mode (``PROMETHEUS_MULTIPROC_DIR``, which
``roverpath serve`` sets to a fresh directory of its own when N > 1), each process writing its
series to files there and every ``/metrics`` answer summing them all (:data:`MULTIPROC_ENV`).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily
from prometheus_client.multiprocess import MultiProcessCollector
from prometheus_client.registry import Collector

log = logging.getLogger(__name__)

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
REQUEST_BUCKETS_S = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)
#: the route label of a request that matched no route (keeps the label set bounded)
UNMATCHED = "unmatched"
#: set (to a directory) in every process of a multi-process API: the request series of all the
#: processes are kept there, and each process's exposition sums them
MULTIPROC_ENV = "PROMETHEUS_MULTIPROC_DIR"


class StoreCollector(Collector):
    """The store's figures, read at scrape time; a store that cannot be read gives
    ``roverpath_store_up 0`` and none of the others (the scrape itself still succeeds)."""

    def __init__(self, store: Callable[[], Any], queue: str) -> None:
        self._store = store
        self._queue = queue

    def collect(self) -> Iterator[Any]:
        up = GaugeMetricFamily("roverpath_store_up", "1 when the store answered this scrape")
        try:
            figures = self._read()
        except Exception as exc:  # Redis away: say so in the figures, not as a failed scrape
            log.warning("metrics: the store could not be read (%s)", exc)
            up.add_metric([], 0.0)
            yield up
            return
        up.add_metric([], 1.0)
        yield up
        yield from figures

    def _read(self) -> list[Any]:
        store = self._store()
        m = store.metrics
        plans = CounterMetricFamily(
            "roverpath_plans", "Plans that reached each status", labels=["status"]
        )
        for status, count in sorted(m.plan_counts().items()):
            plans.add_metric([status], float(count))
        active = GaugeMetricFamily("roverpath_plans_active", "Plans queued or running now")
        active.add_metric([], float(m.active_plans()))
        queue = GaugeMetricFamily(
            "roverpath_queue_messages", "Jobs waiting in the queue (all priorities)"
        )
        queue.add_metric([], float(m.queue_length(self._queue)))
        workers = GaugeMetricFamily("roverpath_workers_live", "Workers with a live heartbeat")
        workers.add_metric([], float(len(store.workers.live())))
        stages = HistogramMetricFamily(
            "roverpath_stage_duration_seconds",
            "Duration of a plan's jobs by stage",
            labels=["stage"],
        )
        for h in m.stage_histograms():
            buckets = [(repr(b), float(n)) for b, n in h.buckets] + [("+Inf", float(h.count))]
            stages.add_metric([h.stage], buckets, sum_value=h.sum_s)
        return [plans, active, queue, workers, stages]


class ApiMetrics:
    """One API process's registry: request counters and latencies, plus the store's figures."""

    def __init__(self, store: Callable[[], Any], queue: str) -> None:
        # no collect() at registration: the store is not open yet when the app is built
        self.registry = CollectorRegistry(auto_describe=False)
        self.requests = Counter(
            "roverpath_http_requests",
            "HTTP requests answered, by route template, method and status",
            ["route", "method", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "roverpath_http_request_duration_seconds",
            "Time from the request's head to the end of its answer, by route template",
            ["route", "method"],
            buckets=REQUEST_BUCKETS_S,
            registry=self.registry,
        )
        # in multiprocess mode the series above live in files, and what a scrape gets is
        # every process's files summed (not this process's registry alone)
        self.exposed = self.registry
        directory = os.environ.get(MULTIPROC_ENV)
        if directory:
            self.exposed = CollectorRegistry(auto_describe=False)
            MultiProcessCollector(self.exposed, path=directory)
        self.exposed.register(StoreCollector(store, queue))

    def observe(self, route: str, method: str, status: int, seconds: float) -> None:
        self.requests.labels(route, method, str(status)).inc()
        self.latency.labels(route, method).observe(seconds)

    def exposition(self) -> bytes:
        return generate_latest(self.exposed)
