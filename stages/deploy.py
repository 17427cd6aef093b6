"""DVC stage `deploy`: see `uniclothdiff deploy --help`, docs/deploy.md and docs/architecture.md."""
from _run import run

if __name__ == "__main__":
    run("deploy")
