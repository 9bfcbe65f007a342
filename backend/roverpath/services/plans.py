"""Plans: check a request, store it, queue its jobs; read progress and results; cancel.

A service is built per request for one caller (:class:`Access`): a plan of another owner reads
as unknown (404), and a plan may use only a terrain its caller can see.

Work per key: a submit is refused (422) when the plan may need more simulation than the work
budget allows (:mod:`roverpath.pipeline.work`), and (429) when its owner already has
``max_active_plans`` plans active (:class:`roverpath.store.work.ActivePlans`); an accepted plan
job is queued behind its owner's backlog (:mod:`roverpath.jobs.fairness`).
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import anyio.to_thread

from roverpath.dynamics import DynamicsParams
from roverpath.errors import InputError, PlacementError
from roverpath.exports import with_map_columns
from roverpath.jobs.dispatch import JobQueue
from roverpath.jobs.fairness import owner_backlog, rank_priority
from roverpath.observability.context import current_request_id
from roverpath.pipeline import work
from roverpath.pipeline.inputs import (
    PlanningInputs,
    dem_frame_request,
    endpoint_frame,
    planning_inputs,
)
from roverpath.pipeline.result import with_operator_paths
from roverpath.planning.planner import cell_of_point
from roverpath.planning.sweep import MAX_SWEEP_POINTS
from roverpath.services.access import SHARED, Access
from roverpath.services.errors import ConflictError, NotFoundError, TooManyActivePlansError
from roverpath.services.idempotency import Idempotency, fingerprint
from roverpath.services.storage import estimate_result_bytes
from roverpath.services.terrains import unknown_terrain
from roverpath.store import PlanRecord, Store, watch_plan
from roverpath.store.keys import ID_PATTERN, LABEL_PATTERN
from roverpath.store.plan_reads import PlanReads, PlanVersion
from roverpath.store.ratelimit import PendingHit, RateDecision
from roverpath.store.records import CANCELLED, SUCCEEDED
from roverpath.store.work import ActivePlans
from roverpath.terrain import Terrain
from roverpath.terrain.frames import map_xy_of_dem_origin
from roverpath.terrain.soil_map import SoilMap

API_PREFIX = "/api/v1"


@dataclass(frozen=True)
class PlanLimits:
    """Bounds on a plan's work that depend on the deployment (settings)."""

    max_sweep_points: int = 1001
    max_drive_s: float = 3600.0
    budget: work.WorkBudget = field(default_factory=work.WorkBudget)
    max_active_plans: int = 32
    active_retry_after_s: int = 10
    fair_queueing: bool = True

    @classmethod
    def from_settings(cls, settings: Any) -> PlanLimits:
        """The limits of a :class:`~roverpath.settings.Settings`."""
        return cls(
            max_sweep_points=settings.max_sweep_points,
            max_drive_s=settings.max_drive_s,
            budget=work.WorkBudget(
                max_plan_steps=settings.max_plan_steps,
                max_trajectory_rows=settings.max_trajectory_rows,
            ),
            max_active_plans=settings.max_active_plans_per_key,
            active_retry_after_s=settings.active_plans_retry_after_s,
            fair_queueing=settings.fair_queueing,
        )


class PlanService:
    def __init__(
        self,
        store: Store,
        jobs: JobQueue,
        *,
        redis_url: str,
        key_prefix: str,
        access: Access = SHARED,
        limits: PlanLimits | None = None,
        idempotency_ttl_s: int = 24 * 3600,
    ) -> None:
        self.store = store
        self.jobs = jobs
        self.redis_url = redis_url
        self.key_prefix = key_prefix
        self.access = access
        self.limits = limits or PlanLimits()
        self.active = ActivePlans.of(store)
        self.idempotency = Idempotency(store, ttl_s=idempotency_ttl_s)

    # --- submit -------------------------------------------------------------------------------
    def submit(
        self, request: dict[str, Any], *, idempotency_key: str | None = None
    ) -> tuple[PlanRecord, bool]:
        """Check, store and queue a plan once per ``idempotency_key``: (record, replayed)."""

        created: list[PlanRecord] = []

        def create() -> str:
            created.append(self._submit(request))
            return created[0].id

        def exists(plan_id: str) -> bool:
            return self.store.plans.get(plan_id) is not None

        plan_id, replayed = self.idempotency.run(
            self.access, idempotency_key, fingerprint("plans", request), create, exists
        )
        # the first answer is the record as stored (queued), not as a worker may have moved it
        return (created[0] if created else self.get(plan_id)), replayed

    def _submit(self, request: dict[str, Any]) -> PlanRecord:
        """Check everything that can be checked without planning, then store and queue.

        Refused before anything is stored: an unknown terrain (or another owner's), rover or
        soil, planner or simulation settings out of bounds, a start or goal outside the map or
        on nodata, both on one cell, a plan over the work budget; then an owner at its cap of
        active plans (429).
        """
        endpoint_frame(request)  # one frame for start and goal, before the terrain is looked up
        terrain_id = str(request["terrain_id"])
        owned = self.store.terrains.get_record(terrain_id) if ID_PATTERN.match(terrain_id) else None
        terrain = (
            self.endpoint_terrain(terrain_id, request)
            if owned is not None and self.access.can_see(owned.owner)
            else None
        )
        if terrain is None:
            raise NotFoundError(unknown_terrain(terrain_id))
        request = dem_frame_request(request, terrain)  # map or lon/lat: stored in the DEM frame
        inputs = planning_inputs(request)
        self._check_bounds(inputs.spec.sweep.n_points, inputs.simulation_options)
        try:  # the core's own checks (output_hz against dt_s ...)
            params = inputs.dynamics_params()
        except InputError as exc:
            if exc.field and not exc.field.startswith("simulation"):
                exc.field = f"simulation.{exc.field}"
            raise
        start = check_on_terrain(terrain, inputs.start_m, "start")
        goal = check_on_terrain(terrain, inputs.goal_m, "goal")
        if start == goal:
            raise PlacementError(
                f"the start and goal snap to the same cell {list(start)}; put them at least "
                f"one cell ({terrain.resolution_m:g} m) apart.",
                field="goal_m",
            )
        self._check_work(inputs, params)  # after placement: start and goal lie on the map
        if inputs.soil_map_id is not None:
            soil_map = (
                self.store.terrains.get_soil_map_record(terrain_id, inputs.soil_map_id)
                if ID_PATTERN.match(inputs.soil_map_id)
                else None
            )
            if soil_map is None:
                raise NotFoundError(
                    f"terrain {terrain_id} has no soil map {inputs.soil_map_id!r}; store one "
                    f"with POST /api/v1/terrains/{terrain_id}/soil-maps and name its id."
                )
            # an auto threshold is derived on the map's soils: refused now (422) where one of
            # them cannot be driven, as the job would fail
            inputs.on_soils(SoilMap.soils_in_use_of(soil_map))
        owner = self.access.owner
        slot = self.active.reserve(owner, self.limits.max_active_plans)
        if not slot.granted:
            raise TooManyActivePlansError(
                too_many_active(self.limits), retry_after_s=self.limits.active_retry_after_s
            )
        try:
            record = self.store.plans.create(
                terrain_id,
                request,
                owner=owner,
                expected_bytes=estimate_result_bytes(inputs, terrain),  # 413/429 past the quota
                request_id=current_request_id() or "",
            )
            self.active.bind(slot, record.id)
        except Exception:
            with contextlib.suppress(Exception):
                self.active.release(slot)
            raise
        try:
            self.jobs.submit_plan(record.id, self._priority(owner, record.id))
        except Exception:
            # not accepted (the caller gets the error): do not leave a plan nobody will run
            with contextlib.suppress(Exception):
                self.store.plans.fail(record.id, not_queued_problem())
            raise
        return record

    def endpoint_terrain(self, terrain_id: str, request: dict[str, Any]) -> Terrain | None:
        """The terrain in its own frame and shape with only the tiles under the request's start
        and goal read (:meth:`~roverpath.store.terrains.TerrainRepository.load_in_frame`):
        enough for every check of :meth:`_submit`, which looks at the cells of the start and
        goal only; None when the terrain is gone. Start and goal are put in the DEM frame on
        the bare grid first (no tile read), to know which tiles hold them."""
        bare = self.store.terrains.load_in_frame(terrain_id, [])
        if bare is None:
            return None
        if bare[1]:  # a terrain stored before tiles comes whole: nothing more to read
            return bare[0]
        windows = []
        try:
            dem = dem_frame_request(request, bare[0])
            for name in ("start_m", "goal_m"):
                x, y = (float(v) for v in dem[name])
                if bare[0].contains_xy(x, y):
                    row, col = bare[0].nearest_node(x, y)
                    windows.append((row, row + 1, col, col + 1))
        except (InputError, KeyError, TypeError, ValueError):
            return bare[0]  # the checks that follow refuse it, with their own sentence
        loaded = self.store.terrains.load_in_frame(terrain_id, windows)
        return None if loaded is None else loaded[0]

    def _check_work(self, inputs: PlanningInputs, params: DynamicsParams) -> None:
        """The work budget (:mod:`roverpath.pipeline.work`): WorkBudgetError when over."""
        straight_m = math.dist(inputs.start_m, inputs.goal_m)
        runs = inputs.samples + inputs.sensitivity_runs  # extra runs per candidate
        estimate = work.estimate(params, inputs.spec.max_candidates, runs, straight_m)
        work.check(estimate, self.limits.budget, params)

    def _priority(self, owner: str, plan_id: str) -> int | None:
        """The plan job's place in the queue, from its owner's backlog (best effort)."""
        if not self.limits.fair_queueing:
            return None
        try:
            return rank_priority(owner_backlog(self.store, owner, exclude=[plan_id]))
        except Exception:  # ordering is best effort: the plan is queued at the default level
            return None

    def _check_bounds(self, sweep_points: int, simulation: dict[str, Any]) -> None:
        limit = self.limits.max_sweep_points
        if sweep_points > limit:
            raise InputError(
                f"planner.w_l_step gives a sweep of {sweep_points:,} weight sets; this service "
                f"allows 2 to {limit:,} (ROVERPATH_MAX_SWEEP_POINTS, at most "
                f"{MAX_SWEEP_POINTS:,}): use a larger w_l_step or a narrower w_l_min–w_l_max.",
                field="planner.w_l_step",
            )
        drive = simulation.get("max_drive_s")
        if drive is not None and float(drive) > self.limits.max_drive_s:
            raise InputError(
                f"simulation.max_drive_s must lie in (0, {self.limits.max_drive_s:g}] s on this "
                f"service (ROVERPATH_MAX_DRIVE_S), got {float(drive):g} s.",
                field="simulation.max_drive_s",
            )

    # --- read ---------------------------------------------------------------------------------
    def get(self, plan_id: str) -> PlanRecord:
        """The caller's plan; NotFoundError when it does not exist or is another's."""
        record = self.store.plans.get(plan_id) if ID_PATTERN.match(plan_id) else None
        if record is None or not self.access.can_see(record.owner):
            raise NotFoundError(unknown_plan(plan_id))
        return record

    def inputs(self, record: PlanRecord) -> PlanningInputs:
        """A stored plan's request read into typed inputs (it passed them at submit)."""
        return planning_inputs(record.request)

    def owned(self, limit: int) -> list[dict[str, Any]]:
        """The caller's plans, newest first, as small summaries (no results)."""
        return [summary(record) for record in self.store.plans.owned(self.access.owner, limit)]

    def view(self, record: PlanRecord, *, with_result: bool = True) -> dict[str, Any]:
        """The plan as GET /api/v1/plans/{id} shows it."""
        out = plan_view(record)
        if with_result and record.status == SUCCEEDED:
            out["result"] = self.result(record)
        return out

    def result(self, record: PlanRecord) -> dict[str, Any] | None:
        """The stored result with the plan's driven operator paths merged in
        (:func:`merged_result`)."""
        return merged_result(self.store, record)

    def paths_version(self, record: PlanRecord) -> int | None:
        """For a succeeded plan, the version of its operator paths (None without any, or
        before success): its result is merged with them, so its ETag follows it too."""
        if record.status != SUCCEEDED:
            return None
        return self.store.operator_paths.version(record.id)

    def view_json(self, record: PlanRecord, paths_version: int | None = None) -> bytes:
        """:meth:`view` as JSON bytes, the stored result spliced in as stored (GET is the
        endpoint clients poll: parsing and re-serialising the result each time is the cost
        this avoids). A plan with operator paths (``paths_version`` not None) is answered by
        :meth:`view`: its result is merged with them."""
        if record.status == SUCCEEDED and paths_version is not None:
            return json.dumps(self.view(record), separators=(",", ":"), allow_nan=False).encode()
        raw = self.store.plans.get_result_json(record.id) if record.status == SUCCEEDED else None
        return plan_view_json(record, raw)

    def trajectory(self, plan_id: str, label: str) -> dict[str, list[Any]]:
        """One candidate's time series as columns (name → values)."""
        record = self.get(plan_id)
        if not LABEL_PATTERN.match(label) or label not in record.candidates:
            known = ", ".join(record.candidates) or "none yet"
            raise NotFoundError(
                f"plan {plan_id} has no candidate {label!r}; its candidates are: {known}."
            )
        data = self.store.plans.get_trajectory(plan_id, label)
        if data is None:
            status = record.candidates[label]
            if status in ("queued", "running"):
                why = (
                    f"no trajectory yet: candidate {label} is {status}; follow "
                    f"{API_PREFIX}/plans/{plan_id}/events and fetch it when it has finished."
                )
            else:
                why = f"no trajectory: candidate {label} ended as {status!r} without one."
            raise NotFoundError(why)
        return self.in_map_frame(record.terrain_id, as_columns(data))

    def in_map_frame(self, terrain_id: str, columns: dict[str, list[Any]]) -> dict[str, list[Any]]:
        """A time series with ``x_map``/``y_map`` added when the plan's terrain is
        georeferenced (from its stored record alone: no elevation grid is read)."""
        terrain = self.store.terrains.get_record(terrain_id)
        if terrain is None or not terrain.record.get("georeferenced"):
            return columns
        origin_m = tuple(terrain.record["origin_m"])
        return with_map_columns(columns, partial(map_xy_of_dem_origin, origin_m))

    async def events(
        self, plan_id: str, records: AsyncIterator[PlanRecord | None] | None = None
    ) -> AsyncIterator[dict[str, Any] | None]:
        """The plan's view (without the result) after every change; None for a keep-alive.
        ``records``: the API's shared watch (store/events.py ``PlanEvents``), else a
        connection of this stream's own."""
        if records is None:
            records = watch_plan(self.redis_url, self.key_prefix, plan_id)
        async for record in records:
            yield None if record is None else self.view(record, with_result=False)

    # --- cancel -------------------------------------------------------------------------------
    def cancel(self, plan_id: str) -> PlanRecord:
        record = self.get(plan_id)
        if record.status == CANCELLED:
            return record
        if record.terminal:
            raise ConflictError(
                f"plan {plan_id} has already {record.status}; there is nothing to cancel."
            )
        if not self.store.plans.cancel(plan_id):  # it finished meanwhile
            record = self.get(plan_id)
            if record.status != CANCELLED:
                raise ConflictError(
                    f"plan {plan_id} has already {record.status}; there is nothing to cancel."
                )
            return record
        inputs = self.inputs(record)
        if inputs.sensitivity_runs:  # the sensitivity chunks' task ids too
            self.jobs.revoke_plan(
                plan_id,
                list(record.candidates),
                inputs.samples,
                sensitivity_runs=inputs.sensitivity_runs,
            )
        else:
            self.jobs.revoke_plan(plan_id, list(record.candidates), inputs.samples)
        return self.get(plan_id)

    # --- delete -------------------------------------------------------------------------------
    def delete(self, plan_id: str) -> PlanRecord | None:
        """DELETE /api/v1/plans/{id}: an active plan is cancelled (its record answered, as
        :meth:`cancel`); a finished one (succeeded, failed or cancelled) is removed with
        everything it owns and its storage freed (None)."""
        record = self.get(plan_id)
        if not record.terminal:
            return self.cancel(plan_id)
        if self.store.plans.delete(plan_id) == 0:
            raise NotFoundError(unknown_plan(plan_id))
        return None


def summary(record: PlanRecord) -> dict[str, Any]:
    """A plan in a list: enough to pick it, not its result."""
    return {
        "id": record.id,
        "status": record.status,
        "created_at": record.created_at,
        "updated_at": record.updated_at,
        "terrain_id": record.terrain_id,
        "start_m": record.request.get("start_m"),
        "goal_m": record.request.get("goal_m"),
        "recommended": record.recommended,
        "expires_at": record.expires_at,
        "links": {"self": f"{API_PREFIX}/plans/{record.id}"},
    }


def check_on_terrain(terrain: Terrain, xy_m: tuple[float, float], which: str) -> tuple[int, int]:
    """The cell of a start or goal; PlacementError when it is off the map or on nodata."""
    return cell_of_point(terrain, xy_m, which)


def as_columns(data: Any) -> dict[str, list[Any]]:
    """A stored time series as columns, from either columns or a list of row objects."""
    if isinstance(data, dict):
        series = data.get("columns", data)
        return {str(k): list(v) for k, v in series.items() if isinstance(v, list)}
    if isinstance(data, list) and data and isinstance(data[0], dict):
        names = list(data[0])
        return {n: [row.get(n) for row in data] for n in names}
    return {}


def too_many_active(limits: PlanLimits) -> str:
    return (
        f"this API key already has {limits.max_active_plans} plans queued or running, the most "
        "this service allows at once (ROVERPATH_MAX_ACTIVE_PLANS_PER_KEY); wait until one "
        f"finishes (retry after {limits.active_retry_after_s} s) or cancel one with "
        "POST /api/v1/plans/{id}/cancel."
    )


def not_queued_problem() -> dict[str, Any]:
    return {
        "type": "urn:roverpath:problem:not-queued",
        "title": "Plan not queued",
        "status": 503,
        "detail": "the plan was stored but its job could not be queued (Redis did not answer), "
        "so it was not accepted; submit it again.",
    }


def merged_result(store: Store, record: PlanRecord) -> dict[str, Any] | None:
    """The stored result with the plan's driven operator paths merged in
    (:func:`roverpath.pipeline.result.with_operator_paths`: they join the Pareto view and,
    driven on the same draws, compete in ``p_least_energy``)."""
    result = store.plans.get_result(record.id)
    if result is None or store.operator_paths.version(record.id) is None:
        return result
    paths = store.operator_paths.of_plan(record.id)
    inputs = planning_inputs(record.request)
    samples = store.plans.get_samples(record.id) if inputs.uncertainty else None
    terrain = store.terrains.get_record(record.terrain_id)
    georeferenced = terrain is not None and terrain.record.get("georeferenced")
    return with_operator_paths(
        result,
        paths,
        soil=inputs.soil_ref,
        uncertainty=inputs.uncertainty,
        samples=samples,
        map_origin_m=tuple(terrain.record["origin_m"]) if terrain and georeferenced else None,
    )


def plan_view(record: PlanRecord) -> dict[str, Any]:
    """The plan as GET /api/v1/plans/{id} shows it, with ``result`` None."""
    return {
        "id": record.id,
        "status": record.status,
        "terrain_id": record.terrain_id,
        "created_at": record.created_at,
        "updated_at": record.updated_at,
        "version": record.version,
        "progress": {
            "stage": record.stage,
            "fraction": record.fraction,
            "message": record.message,
            "candidates": record.candidates,
            **(
                {"samples": {"done": record.samples_done, "total": record.samples_total}}
                if record.samples_total
                else {}
            ),
        },
        "request": record.request,
        "request_id": record.request_id or None,
        "expires_at": record.expires_at,
        "error": record.error,
        "result": None,
        "links": {
            "self": f"{API_PREFIX}/plans/{record.id}",
            "events": f"{API_PREFIX}/plans/{record.id}/events",
            "terrain": f"{API_PREFIX}/terrains/{record.terrain_id}",
            "paths": f"{API_PREFIX}/plans/{record.id}/paths",
            "geojson": f"{API_PREFIX}/plans/{record.id}/paths.geojson",
        },
    }


def plan_view_json(record: PlanRecord, result_json: bytes | None) -> bytes:
    """:func:`plan_view` as JSON bytes with ``result_json`` (the stored result's JSON text, or
    None) spliced in as it is."""
    view = plan_view(record)
    del view["result"]
    head = json.dumps(view, separators=(",", ":"), allow_nan=False).encode()
    return head[:-1] + b',"result":' + (result_json if result_json is not None else b"null") + b"}"


@dataclass(frozen=True)
class StatusAnswer:
    """What GET /api/v1/plans/{id} answers: its ETag, and the body (None: 304 Not Modified)."""

    etag: str
    body: bytes | None


def plan_etag(
    plan_id: str, version: int, *, with_result: bool, paths_version: int | None = None
) -> str:
    """The strong ETag of a plan's view: its id and version (``.s``: the view without result;
    ``.pN``: a succeeded plan's result merged with its operator paths at their version N)."""
    tag = ("" if with_result else ".s") + (
        f".p{paths_version}" if paths_version is not None else ""
    )
    return f'"{plan_id}.{version}{tag}"'


def etag_matches(if_none_match: str, etag: str) -> bool:
    """RFC 9110 §13.1.2: ``*`` or any listed tag equal to ours (weak comparison: ``W/`` off)."""
    tags = {t.strip().removeprefix("W/") for t in if_none_match.split(",")}
    return "*" in tags or etag in tags


@dataclass(frozen=True)
class ReadBudget:
    """The caller's rate limit, counted by :func:`read_status` in its first round trip:
    ``hit`` is queued with the read, and a decision that does not allow the request raises
    ``refusal(decision)`` before anything about the plan is answered."""

    hit: PendingHit
    refusal: Callable[[RateDecision], Exception]

    def check(self, decision: RateDecision | None) -> None:
        if decision is not None and not decision.allowed:
            raise self.refusal(decision)


async def read_status(
    reads: PlanReads,
    store: Store,
    access: Access,
    plan_id: str,
    *,
    with_result: bool = True,
    if_none_match: str | None = None,
    budget: ReadBudget | None = None,
) -> StatusAnswer:
    """The status read, awaited on the event loop (:mod:`roverpath.store.plan_reads`).

    First the plan's owner and version, with ``budget`` counted, in one command
    (:meth:`PlanReads.probe`): a plan that does not exist or is another key's is a
    :class:`NotFoundError`, the same for both; an ``If-None-Match`` that matches is answered
    304; an answer this process served before for the same ETag (:attr:`PlanReads.bodies`) is
    served again. Otherwise the record and the stored result come in a second round trip and
    the result is spliced in as stored. A succeeded plan with operator paths has its result
    merged with them (:func:`merged_result`, on the blocking ``store`` in the thread pool:
    those plans are few). :func:`read_status_uncached` is the same read without the shortcuts.
    """
    hit = budget.hit if budget is not None else None
    if not ID_PATTERN.match(plan_id):
        if budget is not None:
            budget.check(await reads.charge(budget.hit))
        raise NotFoundError(unknown_plan(plan_id))
    version, decision = await reads.probe(plan_id, hit)
    if budget is not None:
        budget.check(decision)
    etag = _visible_etag(access, plan_id, version, with_result)
    if if_none_match is not None and etag_matches(if_none_match, etag):
        return StatusAnswer(etag, None)
    assert version is not None  # seen by _visible_etag
    served = reads.bodies.peek(etag)
    if served is not None and served[1] == version.owner:
        return StatusAnswer(etag, served[0])
    answer = await _read_and_build(reads, store, access, plan_id, with_result, if_none_match)
    if answer.body is not None:
        reads.bodies.put(answer.etag, answer.body, version.owner, len(answer.body))
    return answer


async def read_status_uncached(
    reads: PlanReads,
    store: Store,
    access: Access,
    plan_id: str,
    *,
    with_result: bool = True,
    if_none_match: str | None = None,
) -> StatusAnswer:
    """The reference of :func:`read_status` (no rate limit): the version's transaction
    (:meth:`PlanReads.version`) when there is an ``If-None-Match``, else the record, and every
    answer built from what was read."""
    if not ID_PATTERN.match(plan_id):
        raise NotFoundError(unknown_plan(plan_id))
    if if_none_match is not None:
        version, _ = await reads.version(plan_id)
        etag = _visible_etag(access, plan_id, version, with_result)
        if etag_matches(if_none_match, etag):
            return StatusAnswer(etag, None)
    return await _read_and_build(reads, store, access, plan_id, with_result, if_none_match)


def _visible_etag(
    access: Access, plan_id: str, version: PlanVersion | None, with_result: bool
) -> str:
    """The plan's current ETag; NotFoundError when there is no such plan or the caller may not
    see it."""
    if version is None or not access.can_see(version.owner):
        raise NotFoundError(unknown_plan(plan_id))
    paths = version.paths_version if with_result and version.status == SUCCEEDED else None
    return plan_etag(plan_id, version.version, with_result=with_result, paths_version=paths)


async def _read_and_build(
    reads: PlanReads,
    store: Store,
    access: Access,
    plan_id: str,
    with_result: bool,
    if_none_match: str | None,
) -> StatusAnswer:
    """The answer built from the plan's record and stored result (one round trip)."""
    read = await reads.record_and_result(plan_id, with_result=with_result)
    record = read.record
    if record is None or not access.can_see(record.owner):
        raise NotFoundError(unknown_plan(plan_id))
    paths = read.paths_version if with_result and record.status == SUCCEEDED else None
    etag = plan_etag(plan_id, record.version, with_result=with_result, paths_version=paths)
    if if_none_match is not None and etag_matches(if_none_match, etag):
        return StatusAnswer(etag, None)  # it changed back between the two reads: still a match
    if not with_result:
        return StatusAnswer(etag, json.dumps(plan_view(record), separators=(",", ":")).encode())
    if paths is not None:
        merged = await anyio.to_thread.run_sync(merged_result, store, record)
        view = {**plan_view(record), "result": merged}
        return StatusAnswer(etag, json.dumps(view, separators=(",", ":"), allow_nan=False).encode())
    return StatusAnswer(etag, plan_view_json(record, read.result_json))


def unknown_plan(plan_id: str) -> str:
    return (
        f"there is no plan {plan_id!r}: it was never submitted, was deleted or expired; submit "
        "one with "
        "POST /api/v1/plans and follow the Location in the answer."
    )
