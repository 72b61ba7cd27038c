"""The active estimator of one API process, reloaded when the store's ACTIVE pointer moves.

``current()`` is called on the request path. At most every ``check_interval_s`` it reads
``store.active_token()`` (one small file read); when the token changed, a background
thread loads and warms the new version while every request keeps being served by the old
one, and the swap is one reference assignment: no request waits for a load. (The very
first model, with nothing to serve yet, is loaded in the calling thread.) A version that
fails to load (IntegrityError, an old artifact format, ...) is logged and the old model
keeps serving; the failed token is remembered, so it is not retried on every request.

The last ``RECENT_MODELS`` models served stay loaded: activating one of them again (a
rollback, or an activation undone) is the swap alone, with no load at all. A version's
artifact never changes once published, and each was digest-checked when it was loaded.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

from ers.errors import ErsError
from ers.estimate.estimator import ErsEstimator, ModelError
from ers.learn.training import load_active
from model_store import IntegrityError, Manifest, ModelStore, validate_version_id
from service.errors import Conflict, Unavailable
from service.metrics import ServiceMetrics

logger = logging.getLogger("ers.service")

Token = tuple[str | None, float]

#: Models kept loaded after serving, the current one included (about 20 MB each).
RECENT_MODELS = 3


@dataclass(frozen=True)
class LoadedModel:
    estimator: ErsEstimator
    manifest: Manifest


class ModelHolder:
    def __init__(
        self, store: ModelStore, *, check_interval_s: float, metrics: ServiceMetrics | None = None
    ) -> None:
        self.store = store
        self.check_interval_s = check_interval_s
        self.metrics = metrics
        self._model: LoadedModel | None = None
        self._token: Token | None = None  # token of the last load attempt
        self._checked_at = float("-inf")  # monotonic s
        self._lock = threading.Lock()  # held while checking the token or loading
        self._loader: threading.Thread | None = None
        self._recent: OrderedDict[str, LoadedModel] = OrderedDict()  # version -> model
        self.last_error: str | None = None

    @property
    def loaded(self) -> LoadedModel | None:
        return self._model

    def refresh(self, *, force: bool = False, wait: bool | None = None) -> None:
        """Reload if the active version changed (and the interval has passed, or force).

        ``wait``: load in the calling thread (default: only when nothing is loaded yet, or
        with ``force``); otherwise the load runs in a background thread and this returns
        at once.
        """
        now = time.monotonic()
        if not force and now - self._checked_at < self.check_interval_s:
            return
        if not self._lock.acquire(blocking=force):
            return  # another thread is checking or loading; serve what we have
        background = False
        try:
            self._checked_at = now
            try:
                token = self.store.active_token()
            except ErsError as exc:
                self._fail(None, f"cannot read the active model pointer: {exc}")
                return
            if token == self._token:
                return
            if token[0] is None:
                self._token = token
                self.last_error = None
                return
            blocking = (force or self._model is None) if wait is None else wait
            if blocking:
                self._load(token)
                return
            background = True
            self._loader = threading.Thread(
                target=self._load_then_release,
                args=(token,),
                name="ers-model-loader",
                daemon=True,
            )
            self._loader.start()
        finally:
            if not background:
                self._lock.release()

    def _load_then_release(self, token: Token) -> None:
        try:
            self._load(token)
        finally:
            self._lock.release()

    def wait_loaded(self, timeout_s: float) -> bool:
        """Wait for a background load to finish (tests, shutdown); True if none runs."""
        loader = self._loader
        if loader is not None:
            loader.join(timeout_s)
            return not loader.is_alive()
        return True

    def _load(self, token: Token) -> None:
        t0 = time.perf_counter()
        version = token[0]
        kept = self._recent.get(version) if version is not None else None
        if kept is not None:
            self._serve(token, kept, "kept loaded since it last served", t0)
            return
        try:
            estimator, manifest = load_active(self.store)
        except ErsError as exc:
            self._fail(token, f"cannot load model version {version}: {exc}")
            return
        except Exception as exc:  # noqa: BLE001 - a bad artifact must not stop serving
            self._fail(token, f"cannot load model version {version}: {type(exc).__name__}")
            return
        self._serve(token, LoadedModel(estimator, manifest), "loaded", t0)

    def _serve(self, token: Token, model: LoadedModel, how: str, t0: float) -> None:
        version = model.manifest.version
        self._recent[version] = model
        self._recent.move_to_end(version)
        while len(self._recent) > RECENT_MODELS:
            self._recent.popitem(last=False)
        self._model = model  # the swap: one reference assignment
        self._token = token
        self.last_error = None
        if self.metrics:
            self.metrics.model_reloads.labels("ok").inc()
        logger.info("serving model version %s (%s, %.2f s)", version, how, time.perf_counter() - t0)

    def _fail(self, token: Token | None, message: str) -> None:
        if token is not None:
            self._token = token
        self.last_error = message
        if self.metrics:
            self.metrics.model_reloads.labels("failed").inc()
        kept = self._model.manifest.version if self._model else None
        logger.error("%s; still serving %s", message, kept or "no model")

    def check_loadable(self, version: str) -> None:
        """Load ``version`` as the API would (digest checked against the manifest, then
        the numeric arrays parsed, never unpickled) without serving it.

        Raises Conflict (409) when it is refused, InvalidVersionId / VersionNotFound (404)
        when there is no such version. The refusal is logged.
        """
        validate_version_id(version)
        try:
            data, _manifest = self.store.load_artifact(version)
            ErsEstimator.from_verified_bytes(data)
        except (IntegrityError, ModelError) as exc:
            reason = str(exc)
        except ErsError:
            raise  # VersionNotFound: 404
        except Exception as exc:  # noqa: BLE001 - whatever the parser hits, refuse
            reason = f"not an ERS model ({type(exc).__name__})"
        else:
            return
        logger.error("refusing to activate model version %s: %s", version, reason)
        raise Conflict(f"refusing to activate model version {version}: {reason}")

    def current(self) -> LoadedModel:
        """The model to serve now; Unavailable (503) when there is none."""
        self.refresh()
        model = self._model
        if model is None:
            reason = "no active model; retrain or activate one"
            if self.last_error:
                reason += f" ({self.last_error})"
            raise Unavailable(reason)
        return model
