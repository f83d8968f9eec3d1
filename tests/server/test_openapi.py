"""Issue 19, item 12: the OpenAPI document says what the server answers, and the docs pages
work offline (their scripts and styles are served by navstudy itself)."""

from __future__ import annotations

import re

from tests.server.conftest import API


def _ops(schema: dict):
    for path, item in schema["paths"].items():
        for method, op in item.items():
            yield method, path, op


def test_every_operation_documents_its_errors(server):
    schema = server.client.get("/openapi.json").json()
    error = {"$ref": "#/components/schemas/ErrorPublic"}
    assert schema["components"]["schemas"]["ErrorPublic"]["required"] == ["detail"]
    assert "HTTPValidationError" not in schema["components"]["schemas"]
    for method, path, op in _ops(schema):
        responses = op["responses"]
        where = f"{method.upper()} {path}"
        assert responses["503"]["content"]["application/json"]["schema"] == error, where
        if op.get("security"):
            for status in ("401", "403", "404"):
                assert responses[status]["content"]["application/json"]["schema"] == error, \
                    (where, status)
        if "requestBody" in op:
            assert {"400", "413", "422"} <= set(responses), where
        if "422" in responses:
            assert responses["422"]["content"]["application/json"]["schema"] == {
                "$ref": "#/components/schemas/ValidationErrorPublic"}, where
    login = schema["paths"][f"{API}/auth/login"]["post"]["responses"]
    assert login["429"]["headers"]["Retry-After"]["schema"]["minimum"] == 1


def test_real_errors_match_the_documented_shape(server):
    """The bodies the server sends for 401, 403, 404, 413 and 422 are the documented ones."""
    study = server.study()
    p = server.participant(study["id"])
    answers = {
        401: server.client.get(f"{API}/studies"),
        403: server.client.get(f"{API}/studies", headers=p.headers),
        404: server.client.get(f"{API}/studies/999999", headers=server.exp),
        413: server.client.post(f"{API}/studies", content=b"x" * 70_000,
                                headers={**server.exp, "Content-Type": "application/json"}),
        422: server.client.post(f"{API}/studies", json={"name": ""}, headers=server.exp),
    }
    for status, r in answers.items():
        assert r.status_code == status, (status, r.text)
        body = r.json()
        assert isinstance(body["detail"], str) and body["detail"], status
        assert set(body) <= {"detail", "errors"}, status
    assert answers[422].json()["errors"][0] == {
        "field": "name", "message": "String should have at least 1 character"}


def test_csv_exports_document_their_media_type(server):
    schema = server.client.get("/openapi.json").json()
    csv_ops = [(m, p) for m, p, op in _ops(schema)
               if "text/csv" in op["responses"].get("200", {}).get("content", {})]
    assert ("get", f"{API}/studies/{{study_id}}/export/surveys") in csv_ops
    study = server.study()
    r = server.client.get(f"{API}/studies/{study['id']}/export/surveys", headers=server.exp)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")


def test_server_side_rules_are_schema_constraints(server):
    schema = server.client.get("/openapi.json").json()["components"]["schemas"]
    login = schema["LoginRequest"]["properties"]
    assert login["username"]["maxLength"] == 100 and login["password"]["minLength"] == 1
    lifetime = schema["InviteLifetime"]["properties"]["days"]
    assert lifetime["exclusiveMinimum"] == 0 and lifetime["maximum"] == 3650


def test_layout_names_and_scenario_ids_are_schema_constraints(server):
    """The layouts available are an enum of the stroke's and the training job's ``layout``,
    the largest scenario id the stroke's ``scenario`` maximum; and the server refuses what the
    document rules out (422 with its reason), so the constraint tells the truth."""
    from sim.layout import get_layout, layout_names

    schema = server.client.get("/openapi.json").json()["components"]["schemas"]
    names = layout_names()
    assert names == ["corridor", "room"]
    assert schema["StrokeCreate"]["properties"]["layout"]["enum"] == names
    assert schema["JobCreate"]["properties"]["layout"]["enum"] == names
    top = max(s.id for n in names for s in get_layout(n).scenarios)
    assert schema["StrokeCreate"]["properties"]["scenario"]["maximum"] == top == 3
    p = server.participant(server.study()["id"])
    stroke = server.strokes[0].model_dump()
    for bad, field in (({"layout": "kitchen"}, "layout"), ({"scenario": top + 1}, "scenario")):
        r = server.client.post(f"{API}/participants/{p.id}/demonstrations",
                               json={**stroke, **bad}, headers=p.headers)
        assert r.status_code == 422 and field in r.text.lower(), r.text
    r = server.client.post(f"{API}/participants/{p.id}/training-jobs",
                           json={"layout": "kitchen"}, headers=server.exp)
    assert r.status_code == 422 and "kitchen" in r.text, r.text


def test_docs_and_redoc_work_offline(server):
    for page in ("/docs", "/redoc"):
        html = server.client.get(page).text
        sources = re.findall(r"(?:src|href)='([^']+)'", html)
        assert sources, page
        for src in sources:
            assert src.startswith("/static/"), (page, src)  # nothing from the internet
            r = server.client.get(src)
            assert r.status_code == 200 and len(r.content) > 100, src
        assert "<script>" not in html  # no inline script (the CSP forbids it)
    bundle = server.client.get("/static/swagger-ui/swagger-ui-bundle.js")
    assert "SwaggerUIBundle" in bundle.text[:200_000]
    assert server.client.get("/static/redoc/LICENSE").status_code == 200
