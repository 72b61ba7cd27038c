"""The estimate routes: ``POST /v1/estimate`` (JSON or PNG by Accept) and
``POST /v1/estimate/png``; the flow itself is :func:`ers.estimate.pipeline.estimate_flow`.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated, Any

import orjson
from fastapi import APIRouter, Body, Request, Response
from starlette.concurrency import run_in_threadpool

from ers.estimate.pipeline import estimate_flow
from ers.heatmap import render_png
from service.deps import JsonBody, StateDep, require_home_clear
from service.negotiation import JSON, PNG, VARY, wants_png
from service.responses import (
    COMMON_ERRORS,
    JSON_BODY_ERRORS,
    NO_MODEL_ERRORS,
    POST_ERRORS,
    SCENE_ERRORS,
    error_response,
)
from service.schemas import EstimateRequest, EstimateResponse
from service.state import ServiceState

_EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: A request with verify, advice, keep_out, allowed_region and distance_weight, and the
#: answer the service gave it (made by scripts/estimate_example.py, not written by hand).
ESTIMATE_REQUEST_EXAMPLE = json.loads((_EXAMPLES / "estimate-request.json").read_text())
ESTIMATE_RESPONSE_EXAMPLE = json.loads((_EXAMPLES / "estimate-response.json").read_text())
#: The kitchen: a 0.9 m counter (a slab with a floor), the default wheelchair side-on
#: with its occupant, a bottle (the same as examples/kitchen.json).
KITCHEN_EXAMPLE = json.loads((_EXAMPLES / "kitchen.json").read_text())

router = APIRouter(responses=COMMON_ERRORS)


@router.post(
    "/v1/estimate",
    name="estimate",
    tags=["estimate"],
    dependencies=[JsonBody],
    response_model=EstimateResponse,
    responses={
        200: {
            "content": {
                PNG: {"schema": {"type": "string", "format": "binary"}},
                JSON: {"example": ESTIMATE_RESPONSE_EXAMPLE},
            },
            "description": "JSON estimate, or a PNG heatmap (`Accept: image/png`)",
            "headers": {
                "X-ERS-Cache": {
                    "description": "`hit` when the same request was answered before by "
                    "this API process with the same model (the answer is reused)",
                    "schema": {"type": "string", "enum": ["hit", "miss"]},
                },
                "Vary": {"description": "Accept", "schema": {"type": "string"}},
            },
        },
        406: error_response(
            "the Accept header accepts neither application/json nor image/png",
            406,
            "not_acceptable",
            "this route answers application/json or image/png, not 'text/csv'",
        ),
        **POST_ERRORS,
        **JSON_BODY_ERRORS,
        **SCENE_ERRORS,
        **NO_MODEL_ERRORS,
    },
    summary="Estimated ERS grid, uncertainty and recommended base pose",
)
async def estimate(
    request: Request,
    state: StateDep,
    body: Annotated[
        EstimateRequest,
        Body(
            openapi_examples={
                "constraints": {
                    "summary": "verified placement with advice and wheelchair constraints",
                    "value": ESTIMATE_REQUEST_EXAMPLE,
                },
                "kitchen": {
                    "summary": "a wheelchair beside a 0.9 m counter, its occupant, a bottle",
                    "value": KITCHEN_EXAMPLE,
                },
            }
        ),
    ],
) -> Response:
    # Accept is read here, not declared as a header parameter: OpenAPI says a parameter
    # named Accept is ignored (the response content types declare what it may ask for)
    png = wants_png(request.headers.get("accept"))  # 406 before any work when neither fits
    return await _estimate_where_it_fits(state, body, png)


@router.post(
    "/v1/estimate/png",
    name="estimate_png",
    tags=["estimate"],
    dependencies=[JsonBody],
    response_class=Response,
    responses={
        200: {
            "content": {PNG: {"schema": {"type": "string", "format": "binary"}}},
            "description": "the heatmap of the estimate (ERS, candidates, recommended base, "
            "obstacles and table), whatever the Accept header says",
        },
        **POST_ERRORS,
        **JSON_BODY_ERRORS,
        **SCENE_ERRORS,
        **NO_MODEL_ERRORS,
    },
    summary="The estimate as a PNG heatmap (for clients generated from this document)",
)
async def estimate_png(state: StateDep, body: Annotated[EstimateRequest, Body()]) -> Response:
    return await _estimate_where_it_fits(state, body, png=True)


#: Cells up to which a plain estimate is computed in the event loop's own thread (a 50 x
#: 50 grid takes about 10 ms); larger grids, verification and advice go to the thread pool.
INLINE_MAX_CELLS = 2500


async def _estimate_where_it_fits(
    state: ServiceState, body: EstimateRequest, png: bool
) -> Response:
    """A plain estimate of a usual grid takes a few milliseconds of CPU: computed right
    here it saves the thread pool's two thread switches, a fifth of a request's CPU
    (py-spy). Whatever may take longer (verification plans for about a second, advice
    is one estimate per obstacle, large grids, the first model's load) runs in the pool,
    so that it never holds up the other requests of this process."""
    cells = body.grid.nx * body.grid.ny
    verifying = body.verify is not None and body.verify.top_k > 0
    # with no model loaded yet, the first request loads one (a second or so): not here
    loaded = state.models.loaded is not None
    if loaded and cells <= INLINE_MAX_CELLS and not verifying and not body.advice:
        return _estimate(state, body, png)
    return await run_in_threadpool(_estimate, state, body, png)


def encode_document(doc: dict[str, Any]) -> bytes:
    """Compact JSON of an estimate document (orjson: a tenth of ``json.dumps``'s time).

    orjson writes NaN as null where ``json.dumps(allow_nan=False)`` raised; an estimate
    document never holds one (``estimate_document`` refuses a non-finite grid)."""
    return orjson.dumps(doc, option=orjson.OPT_SERIALIZE_NUMPY)


def _estimate(state: ServiceState, body: EstimateRequest, png: bool) -> Response:
    model = state.models.current()
    require_home_clear(body)
    media = PNG if png else JSON
    key = state.responses.key(model.manifest.version, media, body.model_dump_json())
    cached = state.responses.get(key)
    if cached is not None:
        return Response(cached, media_type=media, headers={"X-ERS-Cache": "hit", **VARY})
    t0 = time.perf_counter()
    scene = body.to_scene()
    verify_k = body.verify.top_k if body.verify is not None else 0
    # the grid depends on the model and the scene alone: a moving wheelchair re-posts an
    # unchanged scene with a new current_position, and only the ranking changes
    grid_key = state.grids.key(model.manifest.version, "grid", scene.canonical_json())
    grid = state.grids.get(grid_key)
    if grid is None:
        # half of the trees on a second thread while a core is idle (one waiting client)
        grid = model.estimator.estimate(scene, helper=state.spare.spare())
        state.grids.put(grid_key, grid)
    doc = estimate_flow(
        model.estimator,
        scene,
        model_version=model.manifest.version,
        top_k=body.top_k,
        current_xy=body.current_position,
        distance_weight=body.distance_weight,
        verify_top_k=verify_k,
        verify=state.verifier.for_request(),
        with_paths=bool(body.verify and body.verify.paths),
        advice=body.advice,
        precomputed=grid,
        started=t0,  # the grid's time too
    )
    if png:
        title = f"Estimated ERS (model {model.manifest.version})"
        out = render_png(doc, title=title, scene=scene)
    else:
        out = encode_document(doc)
    state.responses.put(key, out)
    return Response(out, media_type=media, headers={"X-ERS-Cache": "miss", **VARY})
