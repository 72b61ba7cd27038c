"""HTTP service of the ERS project: ``create_app(Settings())`` builds the FastAPI app.

It enqueues labelling and retraining on RQ by dotted path (never importing ``worker``)
and serves estimates without PyBullet.
"""

from __future__ import annotations

from service.app import create_app
from service.settings import Settings

__all__ = ["Settings", "create_app"]
