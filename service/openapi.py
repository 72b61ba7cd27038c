"""Print the app's OpenAPI document (sorted keys, indent 2), as committed in openapi/.

.venv/bin/python -m service.openapi > openapi/openapi.json
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from service.app import create_app
from service.settings import Settings


def openapi_document() -> dict[str, Any]:
    """The schema of an app with default settings (the schema does not depend on them)."""
    app = create_app(Settings(data_dir=Path("./data"), redis_url=None, admin_token=None))
    return app.openapi()


def openapi_text() -> str:
    return json.dumps(openapi_document(), indent=2, sort_keys=True) + "\n"


def main() -> int:
    print(openapi_text(), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
