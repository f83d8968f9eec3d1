"""Issue 19, item 12, route by route: every answer a route really gives is in the OpenAPI
document with its body shape, and the conflicts (409) each route documents are the ones its code
raises (a table declared here, read from the services, against the document)."""

from __future__ import annotations

import pytest

from server.openapi import route_statuses
from tests.server.conftest import API, EXP_PASSWORD, EXP_USER, bearer, make_server

# (method, path) -> why it can conflict; read from the services' ``Conflict`` raises
EXPECTED_409 = {
    ("post", f"{API}/studies"): "a study of that name exists",
    ("post", f"{API}/studies/{{study_id}}/participants"): "the code is taken or was withdrawn",
    ("post", f"{API}/training-jobs/{{job_id}}/cancel"): "the job has ended",
    ("put", f"{API}/studies/{{study_id}}/condition-order"): "evaluations are prepared",
    ("post", f"{API}/participants/{{participant_id}}/evaluation"): "already prepared, or a "
                                                                   "policy cannot be loaded",
    ("get", f"{API}/participants/{{participant_id}}/evaluation"): "not prepared yet",
    ("post", f"{API}/participants/{{participant_id}}/evaluation/open"): "not prepared or "
                                                                        "episodes not ready",
    ("get", f"{API}/participants/{{participant_id}}/evaluation/episodes"): "not ready",
    ("get", f"{API}/participants/{{participant_id}}/evaluation/ratings"): "not prepared",
}
MISSING = 999_999


@pytest.fixture(scope="module")
def srv(tmp_path_factory, strokes):
    s = make_server(tmp_path_factory.mktemp("routes"), strokes)
    yield s
    s.client.close()


def _ops(schema: dict):
    for path, item in schema["paths"].items():
        for method, op in item.items():
            yield method, path, op


def test_documented_conflicts_are_the_routes_own(srv):
    schema = srv.client.get("/openapi.json").json()
    documented = {(m, p) for m, p, op in _ops(schema) if "409" in op["responses"]}
    assert documented == set(EXPECTED_409), (sorted(documented - set(EXPECTED_409)),
                                             sorted(set(EXPECTED_409) - documented))
    # and every status a route's code raises (itself, its services, its dependencies) is there
    raised = route_statuses(srv.client.app)
    for method, path, op in _ops(schema):
        missing = {str(s) for s in raised.get((method, path), ())} - set(op["responses"])
        assert not missing, (method, path, missing)


def _values(op: dict, ids: dict[str, int], bad_ints: bool) -> dict[str, object]:
    """A value per path parameter: a real record, a missing one, or not a number at all."""
    out: dict[str, object] = {}
    for p in op.get("parameters", []):
        if p["in"] != "path":
            continue
        schema = p.get("schema", {})
        if schema.get("enum"):
            out[p["name"]] = schema["enum"][0]
        elif schema.get("type") == "integer":
            out[p["name"]] = "x" if bad_ints else ids.get(p["name"], MISSING)
        else:
            out[p["name"]] = "room"  # a layout's name
    return out


def _check(method: str, path: str, op: dict, r, problems: list[str]) -> None:
    where = f"{method.upper()} {path} -> {r.status_code}"
    documented = op["responses"].get(str(r.status_code))
    if documented is None:
        problems.append(f"{where}: not documented ({r.text[:120]})")
        return
    kind = r.headers.get("content-type", "").split(";")[0]
    if r.status_code >= 400:
        body = r.json()
        allowed = {"detail", "errors"} if r.status_code == 422 else {"detail"}
        if not (isinstance(body.get("detail"), str) and body["detail"]
                and set(body) <= allowed):
            problems.append(f"{where}: body {body!r} is not the documented error shape")
    elif r.content and kind not in documented.get("content", {}):
        problems.append(f"{where}: {kind} not among {sorted(documented.get('content', {}))}")


def test_every_route_answers_only_what_it_documents(srv):
    """Each route of the document, called for real: anonymous, with a participant's token,
    as the experimenter on real records, on missing ones, with a non-number id, and with an
    oversize body. Every answer must be a documented status with the documented body."""
    schema = srv.client.get("/openapi.json").json()
    study = srv.study()
    p = srv.participant(study["id"])
    ids = {"study_id": study["id"], "participant_id": p.id, **{
        f"{k}_id": v for k, v in srv.populate(p).items()}}
    ops = sorted(_ops(schema), key=lambda o: (o[0] == "delete", o[1].endswith("/logout")))
    problems: list[str] = []
    seen: dict[str, set[int]] = {}
    for method, path, op in ops:
        if path.endswith("/logout"):  # its own token: logging out revokes it
            token = srv.client.post(f"{API}/auth/login", json={
                "username": EXP_USER, "password": EXP_PASSWORD}).json().get("token")
            exp = bearer(token) if token else srv.exp
        else:
            exp = srv.exp
        body = {"json": {}} if "requestBody" in op else {}
        calls = [({}, _values(op, ids, False), body), (p.headers, _values(op, ids, False), body),
                 (exp, _values(op, ids, False), body), (exp, _values(op, {}, False), body)]
        if any(v == "x" for v in _values(op, ids, True).values()):
            calls.append((exp, _values(op, ids, True), body))
        if "requestBody" in op:
            calls.append((exp, _values(op, ids, False),
                          {"content": b" " * 70_000,
                           "headers": {"Content-Type": "application/json"}}))
        for headers, values, extra in calls:
            url = path.format(**values)
            extra = dict(extra)
            r = srv.client.request(method.upper(), url,
                                   headers={**headers, **extra.pop("headers", {})}, **extra)
            seen.setdefault(f"{method} {path}", set()).add(r.status_code)
            _check(method, path, op, r, problems)
    assert not problems, "\n".join(problems)
    answered = set().union(*seen.values())
    # the walk reached every kind of answer it is meant to check
    assert {200, 401, 403, 404, 413, 422} <= answered, answered
