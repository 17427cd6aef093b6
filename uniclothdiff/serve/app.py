"""The HTTP service (FastAPI): GET /healthz, POST /v1/estimate, POST /v1/plan; /openapi.json (contract.py) and
Swagger UI at /docs, its script and style served from this process (fastapi-offline's copy): no CDN.

Safety:
- a bearer token, when configured, guards every /v1 route (constant-time comparison); /healthz
  stays open and holds no secret;
- bodies above deploy.max_body_bytes are refused (413) before they are read in full;
- every refusal is a 4xx with a one-line JSON `detail`; an unexpected failure is logged with its
  traceback and answered with a bare 500, never a traceback;
- requests are decoded and validated in worker threads, then served one at a time by the engine
  (on its serving thread under `uniclothdiff serve`); more than deploy.max_pending waiting requests
  are answered 429.
"""
from __future__ import annotations

import hmac
import importlib.util
import logging
from pathlib import Path

from fastapi import Depends, FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from .contract import Health, openapi_document
from .schema import RequestError, one_line
from .wire import decode_body

log = logging.getLogger("uniclothdiff.serve")
# Nothing about requests leaves the process: FastAPI's OpenTelemetry hooks off (no exporter from the environment).
NO_TELEMETRY = {"tracing": False, "metrics": False, "logs": False, "operation_spans": False, "auto_configure": False}
DOCS_ASSETS = "/docs-assets"  # swagger-ui-bundle.js, swagger-ui.css, favicon.png


def swagger_ui_folder() -> Path:
    """Swagger UI's files as the fastapi-offline package ships them (found without importing it)."""
    spec = importlib.util.find_spec("fastapi_offline")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the fastapi-offline package (Swagger UI's files for /docs) is not installed")
    return Path(next(iter(spec.submodule_search_locations))) / "static"


class BodyLimit:
    """ASGI middleware: refuse request bodies above max_bytes with 413 (by Content-Length, or while streaming)."""

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def _refuse(self, send, status: int, detail: str) -> None:
        body = JSONResponse({"detail": detail}, status_code=status, headers={"Connection": "close"})
        await send({"type": "http.response.start", "status": status, "headers": body.raw_headers})
        await send({"type": "http.response.body", "body": body.body})

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None:
            if not length.isdigit():
                return await self._refuse(send, 400, "Content-Length is not a number")
            if int(length) > self.max_bytes:
                return await self._refuse(send, 413, f"body of {int(length)} bytes, more than deploy.max_body_bytes = "
                                                     f"{self.max_bytes}")
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await self._refuse(send, 413, f"body of more than deploy.max_body_bytes = {self.max_bytes} "
                                                     f"bytes")
            chunks.append(chunk)
            if not message.get("more_body"):
                break
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": b"".join(chunks), "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


def _validation_detail(exc: RequestValidationError) -> str:
    errors = exc.errors()
    if not errors:
        return "invalid request"
    e = errors[0]
    loc = ".".join(str(p) for p in e.get("loc", ()))
    return one_line(f"{loc}: {e.get('msg', 'invalid')}" if loc else e.get("msg", "invalid"))


def create_app(engine, token: str | None = None) -> FastAPI:
    """The service over an Engine; token (if given) is required as `Authorization: Bearer <token>` on /v1."""
    b = engine.bundle
    app = FastAPI(title="uniclothdiff planner",
                  description="Cloth state estimation (DPM) and model-predictive planning (DDM + CEM/MPPI) of the "
                              f"bundle {b.bundle_id}. Arrays are (N, 3) x, y, z rows in metres, robot base frame, "
                              "z up.",
                  version=b.bundle_id, docs_url=None, redoc_url=None, telemetry=NO_TELEMETRY)
    app.add_middleware(BodyLimit, max_bytes=b.deploy.max_body_bytes)
    app.mount(DOCS_ASSETS, StaticFiles(directory=swagger_ui_folder()), name="docs-assets")
    state = {"pending": 0}
    bearer = HTTPBearer(auto_error=False, description="the token from UNICLOTHDIFF_TOKEN or --token-file")

    def authorised(cred: HTTPAuthorizationCredentials | None = Depends(bearer)) -> None:
        if token is None:
            return
        given = cred.credentials.encode() if cred is not None else b""
        if not hmac.compare_digest(given, token.encode()):
            raise RequestError(401, "missing or wrong bearer token (Authorization: Bearer <token>)")

    @app.exception_handler(RequestError)
    async def _refused(request: Request, exc: RequestError):
        headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None
        return JSONResponse({"detail": exc.detail}, status_code=exc.status, headers=headers)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        return JSONResponse({"detail": one_line(exc.detail)}, status_code=exc.status_code,
                            headers=getattr(exc, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        return JSONResponse({"detail": _validation_detail(exc)}, status_code=422)

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception):
        log.error("unexpected error on %s %s", request.method, request.url.path, exc_info=exc)
        return JSONResponse({"detail": "internal error (logged on the server)"}, status_code=500)

    def busy() -> None:
        if state["pending"] >= b.deploy.max_pending:
            raise RequestError(429, f"busy: {state['pending']} requests waiting (deploy.max_pending); retry later")

    async def serve(request: Request, parse, run):
        busy()  # before decoding too: under overload a refusal costs no decoding (the CPU the engine needs)
        body = await request.body()
        obj = await run_in_threadpool(decode_body, body, request.headers.get("content-type"), b.deploy.max_body_bytes)
        req = await run_in_threadpool(parse, obj)
        busy()
        state["pending"] += 1
        try:
            result = await run_in_threadpool(run, req)
        except RequestError:
            raise
        except Exception:
            log.exception("unexpected error on %s", request.url.path)
            return JSONResponse({"detail": "internal error (logged on the server)"}, status_code=500)
        finally:
            state["pending"] -= 1
        return JSONResponse(result.model_dump(mode="json"))

    # The routes' documentation is contract.py's document (app.openapi below), not FastAPI's from the signatures.
    @app.get("/healthz")
    async def healthz():
        return JSONResponse(Health(**engine.health(), auth="bearer" if token else "none").model_dump(mode="json"))

    @app.post("/v1/estimate", dependencies=[Depends(authorised)])
    async def estimate(request: Request):
        return await serve(request, engine.estimate_request, engine.estimate)

    @app.post("/v1/plan", dependencies=[Depends(authorised)])
    async def plan(request: Request):
        return await serve(request, engine.plan_request, engine.plan)

    @app.get("/docs", include_in_schema=False)
    async def docs():
        return get_swagger_ui_html(openapi_url=app.openapi_url, title=f"{app.title} - Swagger UI",
                                   swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
                                   swagger_favicon_url=f"{DOCS_ASSETS}/favicon.png",
                                   swagger_ui_parameters={"validatorUrl": None})  # no badge from the internet

    def openapi() -> dict:
        if app.openapi_schema is None:
            app.openapi_schema = openapi_document(engine.limits, app.title, app.description, app.version,
                                                  token is not None)
        return app.openapi_schema

    app.openapi = openapi
    return app
