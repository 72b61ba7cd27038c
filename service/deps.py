"""FastAPI dependencies of the routes: the app's state, the job queue, a JSON body and
the admin and label tokens (declared once, as typed ``Annotated`` aliases).
"""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.security import APIKeyHeader
from pydantic import SecretStr

from ers.scene import Scene
from service.errors import Forbidden, Unauthorized, Unavailable, UnsupportedMediaType
from service.negotiation import JSON
from service.queue import JobQueue
from service.state import ServiceState


async def get_state(request: Request) -> ServiceState:
    state: ServiceState = request.app.state.ers
    return state


StateDep = Annotated[ServiceState, Depends(get_state)]


async def get_jobs(state: StateDep) -> JobQueue:
    if state.jobs is None:
        raise Unavailable("no job queue: ERS_REDIS_URL is not set (or use `ers serve`)")
    return state.jobs


JobsDep = Annotated[JobQueue, Depends(get_jobs)]


async def require_json(request: Request) -> None:
    """415 unless the body is declared as JSON (``application/json`` or ``*/*+json``)."""
    ctype = request.headers.get("content-type", "")
    media = ctype.split(";", 1)[0].strip().lower()
    if media == JSON or (media.startswith("application/") and media.endswith("+json")):
        return
    shown = media or "none"
    raise UnsupportedMediaType(
        f"request body must be JSON: send 'Content-Type: application/json' (got {shown})"
    )


#: The tokens as OpenAPI ``apiKey`` security schemes, so generated clients can carry them.
ADMIN_KEY = APIKeyHeader(
    name="X-Admin-Token",
    scheme_name="AdminToken",
    description="the service's ERS_ADMIN_TOKEN (admin routes)",
    auto_error=False,
)
LABEL_KEY = APIKeyHeader(
    name="X-Label-Token",
    scheme_name="LabelToken",
    description="the service's ERS_LABEL_TOKEN, when it sets one (POST /v1/labels)",
    auto_error=False,
)


def _check_token(expected: SecretStr, given: str | None, header: str, missing: str) -> None:
    """401 when ``given`` is missing (``missing`` says what to send), 403 when wrong."""
    if not given:
        raise Unauthorized(missing, headers={"WWW-Authenticate": header})
    if not hmac.compare_digest(given.encode("utf-8"), expected.get_secret_value().encode("utf-8")):
        raise Forbidden(f"the {header} header is not the configured token")


async def require_admin(
    state: StateDep,
    x_admin_token: Annotated[str | None, Security(ADMIN_KEY)] = None,
) -> None:
    """Admin routes: 403 when no token is configured (routes off), 401 missing, 403 wrong."""
    expected = state.settings.admin_token
    if expected is None:
        raise Forbidden("admin routes are disabled: set ERS_ADMIN_TOKEN on the server")
    _check_token(
        expected,
        x_admin_token,
        "X-Admin-Token",
        "admin route: send the admin token in the X-Admin-Token header",
    )


async def require_label_token(
    state: StateDep,
    x_label_token: Annotated[str | None, Security(LABEL_KEY)] = None,
) -> None:
    """``POST /v1/labels`` when ``ERS_LABEL_TOKEN`` is set: 401 missing, 403 wrong."""
    expected = state.settings.label_token
    if expected is not None:
        _check_token(
            expected,
            x_label_token,
            "X-Label-Token",
            "labelling needs the label token in the X-Label-Token header",
        )


JsonBody = Depends(require_json)
Admin = Depends(require_admin)
LabelToken = Depends(require_label_token)


def require_home_clear(scene: Scene) -> None:
    """422 naming the wheelchair's box when the arm at Home enters it (every motion starts
    at Home, so every cell would be 0): ``ers.robot.home``, before any work is queued or
    done."""
    from fastapi.exceptions import RequestValidationError

    from ers.robot.home import home_conflict

    if scene.wheelchair is None:
        return
    found = home_conflict(scene.wheelchair)
    if found is not None:
        (group, i), msg = found
        raise RequestValidationError(
            [{"loc": ("body", "wheelchair", group, i), "msg": msg, "type": "home_in_collision"}]
        )
