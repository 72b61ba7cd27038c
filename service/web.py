"""The operator's web page: ``/`` and its static files under ``/static/`` (plain HTML, CSS
and JS modules in ``service/static/``; no build step, nothing loaded from outside).

Every answer carries a Content-Security-Policy that allows only this origin, so the page
cannot load anything from a CDN even by mistake. These routes are not part of the API
contract (they are left out of the OpenAPI document).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse
from starlette.staticfiles import StaticFiles
from starlette.types import Message, Receive, Scope, Send

STATIC_DIR = Path(__file__).resolve().parent / "static"

#: Only this origin: scripts, styles, images (canvas exports are data:/blob: URLs), fetch.
CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; form-action 'none'; frame-ancestors 'none'; base-uri 'none'"
)
PAGE_HEADERS = {
    "Content-Security-Policy": CSP,
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    # the page is small and changes with the service: always revalidate
    "Cache-Control": "no-cache",
}

router = APIRouter(include_in_schema=False)


@router.get("/", name="web_page")
def page() -> FileResponse:
    return FileResponse(STATIC_DIR / "index.html", media_type="text/html", headers=PAGE_HEADERS)


class _PageStatic(StaticFiles):
    """Static files with the page's headers (CSP, nosniff, revalidation)."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                headers += [(k.lower().encode(), v.encode()) for k, v in PAGE_HEADERS.items()]
                message["headers"] = headers
            await send(message)

        await super().__call__(scope, receive, send_with_headers)


def install_web(app: FastAPI) -> None:
    """Serve the page at ``/`` and its files at ``/static/``."""
    app.include_router(router)
    app.mount("/static", _PageStatic(directory=STATIC_DIR), name="static")
