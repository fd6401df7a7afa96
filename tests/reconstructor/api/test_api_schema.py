"""The OpenAPI schema: stable operation ids, documented fields and enums."""

from __future__ import annotations

from g4splat_shared.enums import InpainterBackend, Method, Preset
from g4splat_shared.events import JobEventType
from g4splat_shared.jobs import JobStatus

from g4splat.api.app import create_app
from g4splat.api.schemas import JobCreate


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
    ours = ["JobForm", "JobPublic", "JobsPublic", "ArtifactPublic", "InputPublic", "ErrorPublic", "ErrorDetail",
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
    assert set(form["properties"]) == {"files", "options", *JobCreate.model_fields}
    assert form["required"] == ["files"] and form["properties"]["files"]["minItems"] == 1
    assert form["additionalProperties"] is False


def test_form_options_are_never_null_in_the_schema(settings):
    """A form field can be left out but not sent as null: the schema must not offer null."""
    form = create_app(settings).openapi()["components"]["schemas"]["JobForm"]
    for name in ("method", "preset", "views", "inpainter", "options"):
        prop = form["properties"][name]
        assert "anyOf" not in prop and prop.get("type") != "null" and "default" not in prop, (name, prop)


def test_every_reference_resolves(settings):
    spec = create_app(settings).openapi()
    refs = set()

    def walk(node):
        if isinstance(node, dict):
            if isinstance(node.get("$ref"), str):
                refs.add(node["$ref"])
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(spec)
    assert refs and all(ref.startswith("#/components/schemas/") for ref in refs), refs
    assert {ref.rsplit("/", 1)[-1] for ref in refs} <= set(spec["components"]["schemas"])


def test_the_events_schema_describes_each_event_and_its_json_data(settings):
    spec = create_app(settings).openapi()
    event = spec["paths"]["/v1/jobs/{job_id}/events"]["get"]["responses"]["200"]["content"]["text/event-stream"]["schema"]
    data = event["properties"]["data"]
    assert event["required"] == ["event", "data"] and data["contentMediaType"] == "application/json"
    assert data["contentSchema"]["properties"]["type"]["enum"] == [t.value for t in JobEventType]


def test_security_is_documented_only_when_keys_are_required(settings, keyed_settings):
    open_spec = create_app(settings).openapi()
    keyed_spec = create_app(keyed_settings).openapi()
    open_ops = [op for path in open_spec["paths"].values() for op in path.values()]
    assert all("security" not in op for op in open_ops)
    assert "securitySchemes" not in open_spec.get("components", {})
    assert keyed_spec["paths"]["/v1/jobs"]["post"]["security"] and keyed_spec["components"]["securitySchemes"]
