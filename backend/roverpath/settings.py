"""The service's settings: one :class:`Settings`, read from the environment once.

Every variable is ``ROVERPATH_<NAME>`` except the Redis URL, which is ``REDIS_URL``
(``ROVERPATH_REDIS_URL`` works too). Lists (``ROVERPATH_API_KEYS``, ``ROVERPATH_CORS_ORIGINS``)
are comma separated. docs/operations.md has the table. Unsafe or inconsistent values are refused
at start-up with a sentence saying which variable to fix, so a mis-configured API or worker does
not come up at all.
"""

from __future__ import annotations

import ipaddress
from functools import lru_cache
from typing import Annotated, Any, Literal

from pydantic import AliasChoices, Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from roverpath.planning.sweep import MAX_SWEEP_POINTS
from roverpath.terrain.model import MIN_SIDE_CELLS

MiB = 1024 * 1024
GiB = 1024 * MiB


class Settings(BaseSettings):
    """Configuration of the API, the workers and ``make run``; units in the names."""

    model_config = SettingsConfigDict(
        env_prefix="ROVERPATH_", extra="ignore", frozen=True, populate_by_name=True
    )

    redis_url: str = Field(
        default="redis://127.0.0.1:6379/0",
        validation_alias=AliasChoices("REDIS_URL", "ROVERPATH_REDIS_URL"),
        description="Redis for the job queue, job records and results.",
    )
    key_prefix: str = Field(
        default="roverpath",
        description="First segment of every key the store writes (docs/operations.md).",
        pattern=r"^[A-Za-z0-9_.-]{1,64}$",
    )
    queue: str = Field(
        default="roverpath",
        description="Celery queue the API sends jobs to and the workers consume.",
        pattern=r"^[A-Za-z0-9_.-]{1,64}$",
    )
    max_upload_bytes: int = Field(
        default=1024 * MiB, description="Largest request body of a DEM upload.", gt=0
    )
    max_json_bytes: int = Field(
        default=1 * MiB, description="Largest body of any other request.", gt=0
    )
    max_grid_cells: int = Field(
        default=8192 * 8192, description="Largest DEM (rows × cols) accepted.", gt=0
    )
    max_sweep_points: int = Field(
        default=1001,
        ge=2,
        le=MAX_SWEEP_POINTS,
        description="Most weight sets one plan's sweep may have ((w_l_max - w_l_min) / "
        "w_l_step + 1).",
    )
    max_drive_s: float = Field(
        default=3600.0,
        gt=0,
        description="Largest simulation.max_drive_s (simulated seconds of driving) a plan may ask.",
    )
    idempotency_ttl_s: int = Field(
        default=24 * 3600,
        gt=0,
        description="How long an Idempotency-Key is remembered after its first request.",
    )
    rate_limit_window_s: int = Field(
        default=60, gt=0, description="Length of a rate-limit window (fixed windows)."
    )
    rate_limit_reads: int = Field(
        default=12_000,
        ge=0,
        description="Reads (GET) one API key (or client address, without keys) may make per "
        "window; 0: unlimited.",
    )
    rate_limit_writes: int = Field(
        default=1_200,
        ge=0,
        description="Writes (POST, DELETE) one API key (or client address) may make per window; "
        "0: unlimited.",
    )
    plan_soft_time_limit_s: float = Field(default=300.0, gt=0)
    plan_time_limit_s: float = Field(default=330.0, gt=0)
    simulate_soft_time_limit_s: float = Field(default=900.0, gt=0)
    simulate_time_limit_s: float = Field(default=960.0, gt=0)
    evaluate_soft_time_limit_s: float = Field(default=60.0, gt=0)
    evaluate_time_limit_s: float = Field(default=90.0, gt=0)
    terrain_ttl_s: int = Field(
        default=0,
        ge=0,
        description="Terrains (with their soil maps and orthoimages) expire this long after "
        "their last use; 0 (the default): kept until their owner deletes them.",
    )
    plan_ttl_s: int = Field(
        default=0,
        ge=0,
        description="Plans (with their results and operator paths) expire this long after "
        "their last change; 0 (the default): kept until their owner deletes them.",
    )
    worker_heartbeat_s: float = Field(
        default=5.0,
        gt=0,
        description="Period of the worker heartbeat and of each running job's lease (both "
        "live three periods).",
    )
    worker_cache_bytes: int = Field(
        default=256 * MiB,
        ge=0,
        description="Bytes of decoded terrains and planning documents each worker process "
        "keeps for its next jobs (least recently used dropped first; 0: none kept).",
    )
    redis_connect_timeout_s: float = Field(
        default=2.0, gt=0, description="Longest wait to connect to Redis before giving up."
    )
    redis_socket_timeout_s: float = Field(
        default=10.0, gt=0, description="Longest wait for one Redis answer before giving up."
    )
    status_cache_bytes: int = Field(
        default=64 * 1024 * 1024,
        ge=0,
        description="Bytes of GET /api/v1/plans/{id} answers each API process keeps by ETag, "
        "to serve again while the plan has not changed (0: none).",
    )
    redis_outage_tolerance_s: float = Field(
        default=60.0,
        ge=0,
        description="How long a worker's store retries through a Redis outage before the job "
        "fails (the API does not wait: it answers 503 at once).",
    )
    reaper_interval_s: float = Field(
        default=30.0, gt=0, description="Period of the sweep for lost jobs and abandoned plans."
    )
    job_lost_after_s: float = Field(
        default=60.0,
        gt=0,
        description="A started job whose lease has been gone this long (and no job of its plan "
        "alive) is taken as lost: the plan's remaining work is queued again.",
    )
    max_job_attempts: int = Field(
        default=3, ge=1, description="Runs of a plan's work before a lost plan is failed."
    )
    queue_wait_limit_s: float = Field(
        default=3600.0,
        gt=0,
        description="How long a plan's next job may wait in the queue for a free worker.",
    )
    reaper_grace_s: float = Field(
        default=120.0, ge=0, description="Margin on top of the time limits before reaping."
    )
    worker_nice: int = Field(
        default=19,
        ge=0,
        le=19,
        description="Niceness of the worker processes that run jobs: on a machine shared with "
        "the API, jobs yield the CPU to requests (0: same priority).",
    )
    worker_cpu_policy: Literal["idle", "batch", "normal"] = Field(
        default="batch",
        description="Scheduling policy of the worker processes that run jobs, at the worker's "
        "niceness: 'batch' (SCHED_BATCH: a woken request takes the core at once, and a job "
        "keeps a small share against other CPU-bound work), 'idle' (SCHED_IDLE: jobs run only "
        "on CPU nothing else wants) or 'normal'; roverpath/jobs/priority.py says when to "
        "choose which.",
    )
    # upload parsing: every uploaded file and fractal terrain is made in a confined child
    parse_concurrency: int = Field(
        default=2,
        ge=1,
        le=64,
        description="Uploads (and fractal terrains) one API process parses at once; more wait.",
    )
    parse_wait_s: float = Field(
        default=30.0,
        gt=0,
        description="How long an upload waits for a free parse slot before a 503 + Retry-After.",
    )
    parse_timeout_s: float = Field(
        default=120.0, gt=0, description="Wall-clock limit of one parse (422 past it)."
    )
    parse_cpu_s: int = Field(
        default=120, gt=0, description="CPU-time limit of one parse's child process."
    )
    parse_memory_bytes: int = Field(
        default=4096 * MiB,
        ge=256 * MiB,
        description="Address-space limit of one parse's child process.",
    )
    require_sandbox: bool = Field(
        default=False,
        description="Refuse to parse uploads where the kernel has no Landlock to confine the "
        "parser (the label and file-list checks hold either way).",
    )
    # storage
    storage_quota_bytes: int = Field(
        default=1 * GiB,
        ge=0,
        description="Most bytes one API key (without keys: all callers together) may hold in "
        "the store: terrains with their soil maps, plans with their results, trajectories and "
        "operator paths; past it a write is refused (413/429). 0: no quota.",
    )
    redis_maxmemory: str = Field(
        default="2gb",
        pattern=r"^(?i)[0-9]+(b|k|kb|m|mb|g|gb)?$",
        description="maxmemory of the redis-server that make run starts (always with "
        "maxmemory-policy noeviction: when full, writes are refused, nothing is evicted); a "
        "Redis named by REDIS_URL is not changed. docker compose reads the same variable.",
    )
    # work per key
    max_plan_steps: int = Field(
        default=200_000_000,
        gt=0,
        description="Most simulation steps one plan may ask for: candidates (planner."
        "max_candidates) × (1 + soil-uncertainty samples) × steps per run (the simulated time a "
        "run may take, settling included, ÷ simulation.dt_s). Checked when the plan is submitted "
        "(422) and again with the planned paths' lengths before the runs are queued.",
    )
    max_trajectory_rows: int = Field(
        default=2_000_000,
        gt=0,
        description="Most trajectory rows one plan may store: candidates × the simulated time a "
        "run may take × simulation.output_hz.",
    )
    max_active_plans_per_key: int = Field(
        default=32,
        ge=1,
        description="Most plans one API key (without keys: everyone together) may have queued, "
        "planning, simulating or evaluating at once; past it a submit answers 429.",
    )
    active_plans_retry_after_s: int = Field(
        default=10,
        ge=1,
        description="Retry-After of the 429 a submit gets past ROVERPATH_MAX_ACTIVE_PLANS_PER_KEY.",
    )
    fair_queueing: bool = Field(
        default=True,
        description="Order queued jobs by how much work their key has outstanding (message "
        "priorities), so one key's backlog cannot hold back another key's plan; off: first in, "
        "first out.",
    )
    cancel_check_s: float = Field(
        default=0.25,
        gt=0,
        le=5,
        description="How often a running job reads whether its plan was cancelled (it stops "
        "within about this long plus one slice of the simulation).",
    )
    api_keys: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Keys accepted in X-API-Key (or Authorization: Bearer); empty: no auth.",
    )
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="Origins allowed to call the API from a browser."
    )

    # edges: auth, streams, proxies, timeouts
    auth_failures_per_window: int = Field(
        default=20,
        ge=1,
        le=100_000,
        description="Requests with a missing or wrong API key one client address may make per "
        "rate-limit window; past it the address gets 429 for the rest of the window, even with "
        "a right key.",
    )
    max_streams_per_key: int = Field(
        default=20,
        ge=1,
        le=10_000,
        description="Event streams (GET /plans/{id}/events) one API key (or client address, "
        "without keys) may hold open at once, per API process; past it: 429.",
    )
    max_streams: int = Field(
        default=500,
        ge=1,
        le=100_000,
        description="Event streams one API process holds open at once; past it: 503.",
    )
    stream_keepalive_s: float = Field(
        default=15.0,
        ge=0.5,
        le=300.0,
        description="Period of the keep-alive comment on an idle event stream.",
    )
    trusted_proxies: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Addresses or CIDRs of reverse proxies whose X-Forwarded-For, "
        "X-Forwarded-Proto and Forwarded headers are believed; empty: none.",
    )
    max_header_bytes: int = Field(
        default=64 * 1024,
        ge=4 * 1024,
        le=1024 * 1024,
        description="Largest request head (request line and headers); past it: 431.",
    )
    max_header_count: int = Field(
        default=100, ge=16, le=10_000, description="Most header fields a request may have."
    )
    http_parser: Literal["httptools", "h11"] = Field(
        default="httptools",
        description="The HTTP/1.1 parser of the API's server: httptools (C, the faster) or h11 "
        "(pure Python); both with the head limits.",
    )
    header_timeout_s: float = Field(
        default=10.0,
        gt=0,
        le=300.0,
        description="Longest time a client may take to send a request head once it started one "
        "(or once it connected).",
    )
    keepalive_timeout_s: int = Field(
        default=5,
        ge=1,
        le=300,
        description="How long an idle keep-alive connection is kept between requests.",
    )
    body_read_timeout_s: float = Field(
        default=30.0,
        gt=0,
        le=3600.0,
        description="Longest wait for the next piece of a request body; past it: 408 and the "
        "connection is closed.",
    )
    max_connections: int = Field(
        default=1000,
        ge=0,
        le=1_000_000,
        description="Concurrent connections (and requests) one API process serves; past it "
        "uvicorn answers 503 (0: unlimited).",
    )

    @field_validator("api_keys", "cors_origins", "trusted_proxies", mode="before")
    @classmethod
    def _comma_separated(cls, value: Any) -> Any:
        if isinstance(value, str):
            return [part.strip() for part in value.split(",") if part.strip()]
        return value

    @field_validator("redis_url")
    @classmethod
    def _redis_scheme(cls, value: str) -> str:
        if not value.startswith(("redis://", "rediss://", "unix://")):
            raise ValueError(
                f"REDIS_URL must start with redis://, rediss:// or unix://, got {value!r}"
            )
        return value

    @field_validator("api_keys")
    @classmethod
    def _strong_keys(cls, value: list[str]) -> list[str]:
        short = [k for k in value if len(k) < 16]
        if short:
            raise ValueError(
                "every key in ROVERPATH_API_KEYS must be at least 16 characters long; "
                f"{len(short)} is shorter (generate one with `python -c 'import secrets; "
                "print(secrets.token_urlsafe(24))'`)"
            )
        return value

    @field_validator("cors_origins")
    @classmethod
    def _no_wildcard_with_keys(cls, value: list[str]) -> list[str]:
        for origin in value:
            if origin != "*" and not origin.startswith(("http://", "https://")):
                raise ValueError(
                    f"ROVERPATH_CORS_ORIGINS entries must be http(s) origins or *, got {origin!r}"
                )
        return value

    @field_validator("trusted_proxies")
    @classmethod
    def _proxy_networks(cls, value: list[str]) -> list[str]:
        for entry in value:
            try:
                network = ipaddress.ip_network(entry, strict=False)
            except ValueError:
                raise ValueError(
                    "ROVERPATH_TRUSTED_PROXIES entries must be IP addresses or CIDRs "
                    f"(10.0.0.0/8, ::1), got {entry!r}"
                ) from None
            if network.prefixlen == 0:
                raise ValueError(
                    f"ROVERPATH_TRUSTED_PROXIES must not trust every address ({entry!r}): any "
                    "client could then choose the address it is counted as"
                )
        return value

    @model_validator(mode="after")
    def _edges_consistent(self) -> Settings:
        if self.max_streams_per_key > self.max_streams:
            raise ValueError(
                f"ROVERPATH_MAX_STREAMS_PER_KEY ({self.max_streams_per_key}) must not exceed "
                f"ROVERPATH_MAX_STREAMS ({self.max_streams})"
            )
        return self

    @model_validator(mode="after")
    def _consistent(self) -> Settings:
        for stage in ("plan", "simulate", "evaluate"):
            soft = getattr(self, f"{stage}_soft_time_limit_s")
            hard = getattr(self, f"{stage}_time_limit_s")
            if soft >= hard:
                raise ValueError(
                    f"ROVERPATH_{stage.upper()}_SOFT_TIME_LIMIT_S ({soft:g}) must be below "
                    f"ROVERPATH_{stage.upper()}_TIME_LIMIT_S ({hard:g}), so a job can report "
                    "its own timeout before it is killed"
                )
        if self.max_grid_cells < MIN_SIDE_CELLS**2:
            raise ValueError(f"ROVERPATH_MAX_GRID_CELLS must be at least {MIN_SIDE_CELLS**2} cells")
        if "*" in self.cors_origins and self.api_keys:
            raise ValueError(
                "ROVERPATH_CORS_ORIGINS=* together with API keys would let any web page use a "
                "key a browser holds; list the allowed origins instead"
            )
        return self

    def abandon_after_s(self, stage: str) -> float:
        """How long a plan in ``stage`` may go without progress and without a live job before
        the reaper fails it: the wait for a worker, the stage's hard limit, the grace."""
        limit = {
            "queued": 0.0,
            "planning": self.plan_time_limit_s,
            "simulating": self.simulate_time_limit_s,
            "evaluating": self.evaluate_time_limit_s,
        }.get(stage, self.longest_time_limit_s)
        return self.queue_wait_limit_s + limit + self.reaper_grace_s

    @property
    def longest_time_limit_s(self) -> float:
        return max(self.plan_time_limit_s, self.simulate_time_limit_s, self.evaluate_time_limit_s)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings, read from the environment on first use."""
    return Settings()
