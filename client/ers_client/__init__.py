"""Typed Python client of the ERS placement service, for controller software.

Only httpx and pydantic are needed (numpy optionally, for ``Estimate.to_numpy``); it never
imports the service, PyBullet, OMPL or scikit-learn. Connection errors, 429 and 503 are
retried with jittered exponential backoff (honouring ``Retry-After``, 2 s in all by
default); a request gets 0.5 s by default (a 10 Hz control loop's budget; ``verify``
estimates 35 s), and a timeout raises ErsTimeout at once; every HTTP error becomes one
exception class carrying the API's problem details. See ``client/README.md``.
"""

from ers_client._core import RetryPolicy
from ers_client.client import AsyncErsClient, ErsClient
from ers_client.errors import (
    Conflict,
    ErsApiError,
    ErsClientError,
    ErsConnectionError,
    ErsTimeout,
    Forbidden,
    InvalidRequest,
    NotFound,
    RateLimited,
    ServerError,
    Unauthorized,
    Unavailable,
)
from ers_client.models import (
    Advice,
    BestPose,
    Candidate,
    Estimate,
    Health,
    Job,
    Label,
    LabelSummary,
    ModelInfo,
    ModelList,
    PlannedPath,
    Progress,
    VerifiedCandidate,
)

__all__ = [
    "Advice",
    "AsyncErsClient",
    "BestPose",
    "Candidate",
    "Conflict",
    "ErsApiError",
    "ErsClient",
    "ErsClientError",
    "ErsConnectionError",
    "ErsTimeout",
    "Estimate",
    "Forbidden",
    "Health",
    "InvalidRequest",
    "Job",
    "Label",
    "LabelSummary",
    "ModelInfo",
    "ModelList",
    "NotFound",
    "PlannedPath",
    "Progress",
    "RateLimited",
    "RetryPolicy",
    "ServerError",
    "Unauthorized",
    "Unavailable",
    "VerifiedCandidate",
]
