"""The OpenAPI schema: stable operation ids, documented fields and enums."""

from __future__ import annotations

from g4splat.api.app import create_app
from g4splat_shared.enums import InpainterBackend, Method, Preset
from g4splat_shared.jobs import JobStatus


def test_operation_ids_are_stable(settings):
    spec = create_app(settings).openapi()
    ids = {op["operationId"] for path in spec["paths"].values() for op in path.values()}
    assert ids == {
        "create_job",
        "list_jobs",
        "get_job",
        "cancel_job",
        "delete_job",
        "stream_job_events",
        "get_job_artifact",
        "get_job_views",
        "get_job_loops",
        "get_job_image",
        "get_options",
        "healthz",
        "readyz",
    }


def test_every_schema_field_has_a_description_and_enums_are_complete(settings):
    schemas = create_app(settings).openapi()["components"]["schemas"]
    ours = ["JobCreate", "JobPublic", "JobsPublic", "ArtifactPublic", "InputPublic", "ErrorPublic", "ErrorDetail",
            "ReadinessPublic", "StageTiming", "JobError", "OptionsPublic", "UploadLimitsPublic", "JobViewsPublic",
            "CameraViewPublic", "HeldOutViewPublic", "ImagePublic", "JobLoopsPublic", "LoopReportPublic", "LoopViewPublic"]
    for name in ours:
        for field, prop in schemas[name]["properties"].items():
            assert prop.get("description"), f"{name}.{field} has no description"
    for enum, values in (("Method", Method), ("Preset", Preset), ("InpainterBackend", InpainterBackend), ("JobStatus", JobStatus)):
        assert schemas[enum]["enum"] == [v.value for v in values]


def test_create_job_documents_the_upload_and_its_options(settings):
    spec = create_app(settings).openapi()
    body = spec["paths"]["/v1/jobs"]["post"]["requestBody"]["content"]["multipart/form-data"]["schema"]
    ref = body["$ref"].rsplit("/", 1)[-1]
    form = spec["components"]["schemas"][ref]
    assert {"files", "options"} <= set(form["properties"])
    assert any(part.get("$ref", "").endswith("/JobCreate") for part in form.get("allOf", []))
