"""deploy/: every file parses and names the Ray and Python versions pyproject.toml pins."""

import json
import re
import tomllib
from pathlib import Path

import pytest
import yaml
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
YAMLS = sorted(DEPLOY.rglob("*.yaml"))


@pytest.fixture(scope="module")
def pins():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    ray = next(Requirement(d) for d in project["dependencies"] if Requirement(d).name == "ray")
    assert "default" in ray.extras
    target = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["ruff"]["target-version"]  # py311
    return {"ray": ray.specifier, "python": SpecifierSet(project["requires-python"]),
            "python_target": f"{target[2]}.{target[3:]}"}


def ray_versions(text: str) -> set[str]:
    """Every Ray version a deploy file names: rayVersion, RAY_VERSION=, image tags ray<version>."""
    found = set(re.findall(r"rayVersion:\s*[\"']?([0-9][0-9.]*)", text))
    found |= set(re.findall(r"RAY_VERSION=([0-9][0-9.]*)", text))
    found |= set(re.findall(r":ray([0-9]+\.[0-9]+\.[0-9]+)", text))
    return found


def python_versions(text: str) -> set[str]:
    found = set(re.findall(r"PYTHON_VERSION=([0-9]+\.[0-9]+)", text))
    found |= set(re.findall(r"-py([0-9]+\.[0-9]+)\b", text))
    found |= set(re.findall(r"python:([0-9]+\.[0-9]+)", text))
    return found


def test_the_deploy_files_exist():
    names = {p.relative_to(DEPLOY).as_posix() for p in DEPLOY.rglob("*") if p.is_file()}
    assert {"Dockerfile", "README.md", "kuberay/raycluster.yaml", "kuberay/rayjob.yaml", "kuberay/archive-pvc.yaml",
            "kuberay/coordinator-service.yaml", "kuberay/coordinator-ingress.yaml", "ray-up/cluster.yaml",
            "e2e_local.py"} <= names


@pytest.mark.parametrize("path", YAMLS, ids=lambda p: p.relative_to(DEPLOY).as_posix())
def test_yaml_parses(path):
    docs = [d for d in yaml.safe_load_all(path.read_text()) if d is not None]
    assert docs and all(isinstance(d, dict) for d in docs)


def test_same_versions_everywhere(pins):
    files = [DEPLOY / "Dockerfile", *YAMLS]
    rays, pythons = set(), set()
    for f in files:
        text = f.read_text()
        rays |= ray_versions(text)
        pythons |= python_versions(text)
    assert len(rays) == 1, rays  # one exact Ray version across image, manifests and cluster config
    (ray,) = rays
    assert pins["ray"].contains(ray), (ray, str(pins["ray"]))
    assert pythons == {pins["python_target"]}, pythons
    assert pins["python"].contains(pins["python_target"] + ".0")
    assert "torch==2.13.0" in (DEPLOY / "Dockerfile").read_text()


def test_kuberay_manifests(pins):
    cluster = yaml.safe_load((DEPLOY / "kuberay/raycluster.yaml").read_text())
    job = yaml.safe_load((DEPLOY / "kuberay/rayjob.yaml").read_text())
    assert cluster["apiVersion"] == job["apiVersion"] == "ray.io/v1"
    assert cluster["kind"] == "RayCluster" and job["kind"] == "RayJob"
    spec = cluster["spec"]
    head = spec["headGroupSpec"]
    assert head["rayStartParams"]["dashboard-host"] == "0.0.0.0"
    mounts = {m["mountPath"] for c in head["template"]["spec"]["containers"] for m in c.get("volumeMounts", [])}
    assert "/data" in mounts  # the archive volume lives on the head, where the drivers run
    assert spec["workerGroupSpecs"] and all(g["template"]["spec"]["containers"] for g in spec["workerGroupSpecs"])
    assert job["spec"]["clusterSelector"]["ray.io/cluster"] == cluster["metadata"]["name"]
    entry = job["spec"]["entrypoint"].split()
    assert entry[:4] == ["python", "-m", "workers.job", "run"]
    archive = entry[entry.index("--archive") + 1]
    assert archive.startswith("/data/")  # absolute, on the mounted volume
    yaml.safe_load(job["spec"]["runtimeEnvYAML"])


def test_ray_up_config_against_rays_schema():
    import ray

    schema = json.loads((Path(ray.__file__).parent / "autoscaler" / "ray-schema.json").read_text())
    import jsonschema

    cfg = yaml.safe_load((DEPLOY / "ray-up/cluster.yaml").read_text())
    jsonschema.validate(cfg, schema)


def test_ray_up_config_passes_rays_own_check():
    """Ray's own check after filling in the provider's defaults, as `ray up` does. The functions are private: under
    the exact Ray that pyproject.toml pins they exist, so their absence fails here (a Ray bump must look again)."""
    from ray.autoscaler._private.util import prepare_config, validate_config

    validate_config(prepare_config(yaml.safe_load((DEPLOY / "ray-up/cluster.yaml").read_text())))


def test_entrypoint_module_is_importable():
    import workers.job

    assert callable(workers.job.main)
