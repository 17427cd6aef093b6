"""The published OpenAPI schema is the contract the service enforces (serve/contract.py), checked by a fuzzer no
one here wrote: Schemathesis generates requests from /openapi.json alone, valid and invalid, and runs all of its
checks against a served tiny bundle. Schema-valid requests must be served, invalid ones refused with a documented
4xx, every status and body must be the documented one, and the bearer rule must be what the schema says.
/docs renders from the service's own copy of Swagger UI."""
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import httpx
import pytest

from uniclothdiff.serve.app import create_app
from uniclothdiff.serve.contract import openapi_document
from uniclothdiff.serve.engine import Engine
from uniclothdiff.serve.schema import GarmentLimits
from uniclothdiff.serve.server import BackgroundServer

TOKEN = "t0ken-for-the-contract-0123456789"
ST = Path(sys.executable).with_name("st")
# The fuzzer probes every bound: at the tiny study's caps a plan at max budget with uncertainty takes ~20 s on two
# cores, so the served bundle gets small caps (the schema is built from whatever the caps are).
CAPS = {"max_points": 256, "min_points": 8, "max_history": 2, "max_iterations": 2, "max_samples": 4,
        "max_horizon": 3, "uncertainty_samples": 2}
ERROR = {"$ref": "#/components/schemas/Error"}


@pytest.fixture(scope="module")
def small(engine):
    return Engine(replace(engine.bundle, deploy=engine.bundle.deploy.model_copy(update=CAPS)))


def schemathesis_run(url: str, folder: Path, examples: int, *extra: str) -> subprocess.CompletedProcess:
    """`st run URL/openapi.json --checks all` with a fixed seed; any warning (e.g. 'mostly rejected') fails it too."""
    config = folder / "schemathesis.toml"
    config.write_text("[warnings]\nfail-on = true\n")
    return subprocess.run([str(ST), "--config-file", str(config), "--no-color", "run", f"{url}/openapi.json",
                           "--checks", "all", "--seed", "37", "-n", str(examples), "--workers", "1", *extra],
                          cwd=folder, capture_output=True, text=True, timeout=600)


def generated(output: str) -> int:
    return int(re.search(r"(\d+) generated", output).group(1))


def test_the_schema_states_the_bundles_garments_shapes_one_of_rules_statuses_and_security(engine):
    doc = create_app(engine).openapi()
    s, d = doc["components"]["schemas"], engine.bundle.deploy
    assert s["EstimateRequest"]["properties"]["garment"]["enum"] == ["cloth"]
    assert [(a["minimum"], a["maximum"]) for a in s["Point"]["prefixItems"]] == list(zip(d.workspace_min_m,
                                                                                         d.workspace_max_m))
    assert (s["Cloud"]["minItems"], s["Cloud"]["maxItems"]) == (d.min_points, d.max_points)
    assert (s["Mesh.cloth"]["minItems"], s["Mesh.cloth"]["maxItems"]) == (64, 64)
    assert [b["$ref"].rsplit("/", 1)[1] for b in s["State.cloth"]["oneOf"]] == ["CloudState", "MeshState.cloth"]
    assert s["PlanRequest.cloth"]["properties"]["held_vertex"]["anyOf"][0]["maximum"] == 63
    assert s["Budget"]["properties"]["samples"]["anyOf"][0]["maximum"] == d.max_samples
    for path in ("/v1/estimate", "/v1/plan"):
        op = doc["paths"][path]["post"]
        assert set(op["responses"]) == {"200", "400", "413", "415", "422", "429", "500"}
        errors = [r["content"]["application/json"]["schema"] for k, r in op["responses"].items() if k != "200"]
        assert errors and all(e == ERROR for e in errors)
        assert op["security"] == [{}, {"HTTPBearer": []}]  # loopback without a token: optional
        guarded = create_app(engine, TOKEN).openapi()["paths"][path]["post"]
        assert guarded["security"] == [{"HTTPBearer": []}] and guarded["responses"]["401"]["content"]
    assert doc["paths"]["/healthz"]["get"]["responses"]["200"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/Health"}


def test_each_garment_is_a_branch_of_the_plan_request_with_its_own_vertices_and_embodiment(engine):
    lim = replace(engine.limits, garments={"cloth": GarmentLimits(64, 2, "gripper"),
                                           "t shirt": GarmentLimits(100, 3, "hand")})
    s = openapi_document(lim, "t", "d", "v", token=False)["components"]["schemas"]
    plan = s["PlanRequest"]
    assert plan["discriminator"]["mapping"] == {"cloth": "#/components/schemas/PlanRequest.cloth",
                                                "t shirt": "#/components/schemas/PlanRequest.t_shirt"}
    shirt = s["PlanRequest.t_shirt"]["properties"]
    assert shirt["garment"]["enum"] == ["t shirt"] and shirt["embodiment"]["anyOf"][0]["enum"] == ["hand"]
    assert s["Mesh.t_shirt"]["minItems"] == s["Mesh.t_shirt"]["maxItems"] == 100
    assert s["EstimateRequest"]["properties"]["garment"]["enum"] == ["cloth", "t shirt"]


def test_schemathesis_finds_no_failure_on_loopback_without_a_token(small, tmp_path):
    with BackgroundServer(create_app(small)) as url:
        r = schemathesis_run(url, tmp_path, 25)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-6000:]
    assert "mostly rejected" not in out and generated(out) >= 150, out[-3000:]


def test_schemathesis_finds_no_failure_with_a_token_and_every_unauthorised_request_gets_401(small, tmp_path):
    with BackgroundServer(create_app(small, TOKEN)) as url:
        r = schemathesis_run(url, tmp_path, 10, "-H", f"Authorization: Bearer {TOKEN}")
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-6000:]
    assert "mostly rejected" not in out and generated(out) >= 60, out[-3000:]


def test_schemathesis_catches_a_schema_that_admits_what_the_service_refuses(small, tmp_path):
    """The fuzzer's side of the bargain: a schema whose clouds may have a single point is caught (ST202)."""
    app = create_app(small)
    doc = app.openapi()
    doc["components"]["schemas"]["Cloud"]["minItems"] = 1
    with BackgroundServer(app) as url:
        r = schemathesis_run(url, tmp_path, 5, "--include-path", "/v1/estimate", "--phases", "coverage")
    out = r.stdout + r.stderr
    assert r.returncode != 0 and "Schema-valid request rejected" in out, out[-3000:]


def test_docs_and_every_asset_they_reference_come_from_the_service_itself(url):
    page = httpx.get(f"{url}/docs")
    assert page.status_code == 200
    refs = set(re.findall(r'(?:src|href)="([^"]+)"', page.text)) | set(re.findall(r"url: '([^']+)'", page.text))
    assert refs == {"/docs-assets/swagger-ui-bundle.js", "/docs-assets/swagger-ui.css", "/docs-assets/favicon.png",
                    "/openapi.json"}, refs
    for ref in sorted(refs):
        r = httpx.get(f"{url}{ref}")
        assert r.status_code == 200 and len(r.content) > 500, ref
    js = httpx.get(f"{url}/docs-assets/swagger-ui-bundle.js").text
    assert "SwaggerUIBundle" in js and '"validatorUrl": null' in page.text  # no badge fetched from the validator
