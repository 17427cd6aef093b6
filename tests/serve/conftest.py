"""Fixtures of the deployment tests: the tiny study, a bundle built from it, an engine, the service in a thread."""
import pytest
from serve_helpers import make_study


@pytest.fixture(scope="session")
def study(tmp_path_factory):
    return make_study(tmp_path_factory.mktemp("study"))


@pytest.fixture(scope="session")
def bundle_dir(study):
    from uniclothdiff.serve.bundle import build_bundle

    out = study.root / "bundle"
    build_bundle(study.params, study.models, study.assets, out)
    return out


@pytest.fixture(scope="session")
def engine(bundle_dir):
    from uniclothdiff.serve.bundle import load_bundle
    from uniclothdiff.serve.engine import Engine

    return Engine(load_bundle(bundle_dir))


@pytest.fixture(scope="module")
def url(engine):
    from uniclothdiff.serve.app import create_app
    from uniclothdiff.serve.server import BackgroundServer

    with BackgroundServer(create_app(engine)) as u:
        yield u
