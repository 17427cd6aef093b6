"""The HTTP service (FastAPI): GET /healthz, POST /v1/estimate, POST /v1/plan, OpenAPI docs at /docs.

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
import logging

from fastapi import Depends, FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.exceptions import HTTPException as StarletteHTTPException

from .schema import EstimateRequest, EstimateResponse, PlanRequest, PlanResponse, RequestError, one_line
from .wire import JSON, NPZ, decode_body

log = logging.getLogger("uniclothdiff.serve")
# Nothing about requests leaves the process: FastAPI's OpenTelemetry hooks off (no exporter from the environment).
NO_TELEMETRY = {"tracing": False, "metrics": False, "logs": False, "operation_spans": False, "auto_configure": False}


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


def _body_doc(model) -> dict:
    return {"requestBody": {"required": True, "content": {
        JSON: {"schema": {"$ref": f"#/components/schemas/{model.__name__}"}},
        NPZ: {"schema": {"type": "string", "format": "binary"},
              "description": "zip of .npy members: `request` (0-d string: the non-array fields as JSON) and one "
                             "member per array at its dotted path, e.g. `observation.points`"}}}}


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
                  version=b.bundle_id, docs_url="/docs", redoc_url=None, telemetry=NO_TELEMETRY)
    app.add_middleware(BodyLimit, max_bytes=b.deploy.max_body_bytes)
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

    async def serve(request: Request, parse, run):
        body = await request.body()
        obj = await run_in_threadpool(decode_body, body, request.headers.get("content-type"), b.deploy.max_body_bytes)
        req = await run_in_threadpool(parse, obj)
        if state["pending"] >= b.deploy.max_pending:
            raise RequestError(429, f"busy: {state['pending']} requests waiting (deploy.max_pending); retry later")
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

    @app.get("/healthz", summary="bundle id, code and params hashes, garments, device, limits (no authentication)")
    async def healthz() -> dict:
        return {**engine.health(), "auth": "bearer" if token else "none"}

    @app.post("/v1/estimate", response_model=EstimateResponse, dependencies=[Depends(authorised)],
              summary="segmented point cloud + garment -> template-ordered mesh vertices (scale + ICP aligned)",
              openapi_extra=_body_doc(EstimateRequest))
    async def estimate(request: Request):
        return await serve(request, engine.estimate_request, engine.estimate)

    @app.post("/v1/plan", response_model=PlanResponse, dependencies=[Depends(authorised)],
              summary="observation + goal -> grasp point and end-effector waypoints (base frame)",
              openapi_extra=_body_doc(PlanRequest))
    async def plan(request: Request):
        return await serve(request, engine.plan_request, engine.plan)

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            comps = schema.setdefault("components", {}).setdefault("schemas", {})
            for model in (EstimateRequest, PlanRequest):
                s = model.model_json_schema(ref_template="#/components/schemas/{model}")
                comps.update(s.pop("$defs", {}))
                comps[model.__name__] = s
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi
    return app
