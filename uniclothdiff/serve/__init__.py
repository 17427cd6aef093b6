"""Deployment: the self-contained bundle, the in-process engine, the HTTP service and its client.

    bundle.py     build / verify / load models/bundle (manifest with the sha256 of every file)
    alignment.py  scale + ICP of a mesh estimate onto its point cloud
    schema.py     request / response models and validation (one-line reasons, HTTP statuses)
    contract.py   the OpenAPI document built from the bundle: the contract the service enforces
    wire.py       JSON and NPZ request bodies
    engine.py     estimate and plan over a loaded bundle, seeded per request, one request at a time
    app.py        the FastAPI app: routes, bearer token, body limit, error handling
    server.py     starting it (loopback unless a token is set), BackgroundServer for tests
    client.py     the Python client (httpx)
    once.py       `uniclothdiff plan-once`: one plan for a capture file, in process or from a service
    stage.py      the deploy stage: build, fresh-process check, publish
    trajectory.py optional waypoints -> joint trajectory with SAPIEN's Pinocchio model of a URDF
                  (SAPIEN comes with the study extra)

Modules import their heavy dependencies (torch, FastAPI, open3d) themselves; importing the
package is cheap.
"""
