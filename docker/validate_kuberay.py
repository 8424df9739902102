"""Validate docker/'s KubeRay manifests against KubeRay's CRD schemas, strictly (jsonschema, pyyaml).

    python docker/validate_kuberay.py CRD.yaml [CRD.yaml ...]
    python docker/validate_kuberay.py --kuberay-git PATH --ref v1.5.1 [--ref v1.7.0 ...]

CRD.yaml: KubeRay's CustomResourceDefinitions (ray-operator/config/crd/bases/ray.io_rayclusters.yaml and
ray.io_rayjobs.yaml of github.com/ray-project/kuberay); with --kuberay-git they are read from a clone
of that repository at each --ref. Every RayCluster / RayJob document of docker/kuberay-*.yaml is
validated against the ray.io/v1 schema of its kind. Strict: as with `kubectl apply --validate=strict`, a
field the schema does not declare is an error (a CRD's schema lists properties without
``additionalProperties: false``, and the API server would drop an unknown field, a misspelt
``authOption`` say, without a word). Exit status 0 when every document passes.
"""

from __future__ import annotations

import argparse
import copy
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path

import jsonschema
import yaml

HERE = Path(__file__).resolve().parent
MANIFESTS = (HERE / "kuberay-raycluster.yaml", HERE / "kuberay-rayjob.yaml")
CRD_FILES = ("ray.io_rayclusters.yaml", "ray.io_rayjobs.yaml")
CRD_DIR = "ray-operator/config/crd/bases"


def crd_schemas(texts: Iterable[str], version: str = "v1") -> dict[str, dict]:
    """``{kind: openAPIV3Schema}`` of the CRDs in ``texts`` (YAML), for API version ``version``."""
    schemas = {}
    for text in texts:
        for doc in yaml.safe_load_all(text):
            if not doc or doc.get("kind") != "CustomResourceDefinition":
                continue
            for ver in doc["spec"]["versions"]:
                if ver["name"] == version:
                    schemas[doc["spec"]["names"]["kind"]] = ver["schema"]["openAPIV3Schema"]
    return schemas


def strict(schema: dict) -> dict:
    """A copy of ``schema`` in which every object with declared properties forbids undeclared ones."""
    schema = copy.deepcopy(schema)

    def walk(node):
        if isinstance(node, dict):
            if ("properties" in node and "additionalProperties" not in node
                    and not node.get("x-kubernetes-preserve-unknown-fields")):
                node["additionalProperties"] = False
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(schema)
    return schema


def validate(doc: dict, schema: dict) -> list[str]:
    """Error messages (``path: message``) of ``doc`` against ``schema`` made strict; [] when it is valid."""
    validator = jsonschema.Draft7Validator(strict(schema))
    errors = sorted(validator.iter_errors(doc), key=lambda e: list(map(str, e.absolute_path)))
    return [f"{'.'.join(map(str, e.absolute_path)) or '<root>'}: {e.message}" for e in errors]


def validate_manifests(schemas: dict[str, dict], manifests: Iterable[Path] = MANIFESTS) -> list[str]:
    """One line per checked document (``OK`` or its errors). Kinds without a schema are not checked."""
    lines = []
    for path in manifests:
        for doc in yaml.safe_load_all(path.read_text()):
            if not doc or doc.get("kind") not in schemas:
                continue
            errors = validate(doc, schemas[doc["kind"]])
            where = f"{path.name} {doc['kind']} {doc['metadata']['name']}"
            lines.append(f"{where}: OK" if not errors else f"{where}: FAILED\n  " + "\n  ".join(errors))
    return lines


def _git_texts(repo: str, ref: str) -> list[str]:
    return [subprocess.run(["git", "-C", repo, "show", f"{ref}:{CRD_DIR}/{name}"], check=True,
                           capture_output=True, text=True).stdout for name in CRD_FILES]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("crds", nargs="*", help="CRD YAML files")
    parser.add_argument("--kuberay-git", help="a clone of github.com/ray-project/kuberay")
    parser.add_argument("--ref", action="append", default=[], help="tag or commit of --kuberay-git")
    args = parser.parse_args(argv)
    sources = [(", ".join(args.crds), [Path(p).read_text() for p in args.crds])] if args.crds else []
    sources += [(f"KubeRay {ref}", _git_texts(args.kuberay_git, ref)) for ref in args.ref]
    if not sources:
        parser.error("give CRD files or --kuberay-git with --ref")
    failed = False
    for label, texts in sources:
        schemas = crd_schemas(texts)
        print(f"== {label}: schemas for {', '.join(sorted(schemas))}")
        for line in validate_manifests(schemas):
            print(line)
            failed |= not line.endswith(": OK")
        missing = {"RayCluster", "RayJob"} - set(schemas)
        if missing:
            print(f"no schema for {', '.join(sorted(missing))}")
            failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
