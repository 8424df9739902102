"""docker/validate_kuberay.py: strict CRD-schema validation of the KubeRay manifests.

KubeRay's own CRDs (1-2 MB of generated YAML each) are not part of this repository, so these tests run
the validator on a small CRD written here; the run against KubeRay v1.5.0 / v1.5.1 / v1.7.0's CRDs is in
benchmarks/results/kuberay_schema.md (command in docs/cluster.md).
"""

from __future__ import annotations

import yaml

from tests.script_module import load_script

vk = load_script("docker/validate_kuberay.py")

CRD = """
apiVersion: apiextensions.k8s.io/v1
kind: CustomResourceDefinition
metadata: {name: rayclusters.ray.io}
spec:
  group: ray.io
  names: {kind: RayCluster, plural: rayclusters}
  versions:
    - name: v1
      schema:
        openAPIV3Schema:
          type: object
          properties:
            apiVersion: {type: string}
            kind: {type: string}
            metadata: {type: object}
            spec:
              type: object
              properties:
                rayVersion: {type: string}
                authOptions:
                  type: object
                  properties:
                    mode: {type: string, enum: [disabled, token]}
                headGroupSpec:
                  type: object
                  properties:
                    rayStartParams: {type: object, additionalProperties: {type: string}}
                    template: {type: object, x-kubernetes-preserve-unknown-fields: true}
"""


def _cluster(**spec):
    return {"apiVersion": "ray.io/v1", "kind": "RayCluster", "metadata": {"name": "c"},
            "spec": {"rayVersion": "2.61.0", "authOptions": {"mode": "token"},
                     "headGroupSpec": {"rayStartParams": {"num-cpus": "0"},
                                       "template": {"spec": {"anything": 1}}}, **spec}}


def test_crd_schemas_are_read_per_kind_and_version():
    schemas = vk.crd_schemas([CRD])
    assert set(schemas) == {"RayCluster"} and schemas["RayCluster"]["type"] == "object"
    assert vk.crd_schemas([CRD], version="v1alpha1") == {}


def test_validation_is_strict_about_fields_the_schema_does_not_declare():
    schema = vk.crd_schemas([CRD])["RayCluster"]
    assert vk.validate(_cluster(), schema) == []  # preserve-unknown-fields: the pod template is free-form
    misspelt = _cluster()
    misspelt["spec"]["authOption"] = misspelt["spec"].pop("authOptions")
    assert vk.validate(misspelt, schema) == [
        "spec: Additional properties are not allowed ('authOption' was unexpected)"]
    assert vk.validate(_cluster(authOptions={"mode": "on"}), schema) == [
        "spec.authOptions.mode: 'on' is not one of ['disabled', 'token']"]
    bad_param = _cluster()
    bad_param["spec"]["headGroupSpec"]["rayStartParams"]["num-cpus"] = 0  # KubeRay wants strings
    assert vk.validate(bad_param, schema) == [
        "spec.headGroupSpec.rayStartParams.num-cpus: 0 is not of type 'string'"]
    assert "additionalProperties" not in schema["properties"]["spec"]  # strict() copies, never edits


def test_manifests_are_checked_document_by_document(tmp_path):
    manifest = tmp_path / "m.yaml"
    good, bad = _cluster(), _cluster(ttlSecondsAfterFinished=60)
    bad["metadata"]["name"] = "bad"
    other = {"apiVersion": "v1", "kind": "PersistentVolumeClaim", "metadata": {"name": "p"}}
    manifest.write_text(yaml.safe_dump_all([good, other, bad]))
    lines = vk.validate_manifests(vk.crd_schemas([CRD]), [manifest])
    assert lines[0] == "m.yaml RayCluster c: OK"  # the PVC has no schema here and is not checked
    assert lines[1].startswith("m.yaml RayCluster bad: FAILED")
    assert "'ttlSecondsAfterFinished' was unexpected" in lines[1]
    assert len(lines) == 2


def test_the_command_line_fails_on_an_invalid_manifest(tmp_path, capsys):
    crd = tmp_path / "crd.yaml"
    crd.write_text(CRD)
    assert vk.main([str(crd)]) == 1  # the repository's RayCluster uses fields this small CRD lacks; no RayJob
    out = capsys.readouterr().out
    assert "kuberay-raycluster.yaml RayCluster climb: FAILED" in out and "no schema for RayJob" in out
