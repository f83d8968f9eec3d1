"""Who may use which route: one matrix generated from the app's route table.

Every REST route and every dashboard page or action is called as six callers: anonymous, a
participant's invite token, an experimenter who is not a member of the study, a member, the
owner and an admin. What each may do is derived, not listed by hand:

- REST: a route without an auth dependency is public; one that depends on
  ``CurrentExperimenter`` is for experimenters; one on ``PrincipalDep`` also for the
  participant (their own records: the ids filled in are theirs). A route whose path names a
  study's record (``membership.study_of``) is for the study's members only, an owner-route
  (``membership.OWNER_ROUTES``) for its owners; admins may do everything.
- Dashboard: each page declares its level (``server.dashboard.auth.access``).

"Allowed" means the caller got past authorisation (any status but 401/403 and no redirect to
the sign-in page; a 404, 409 or 422 on an empty body is fine), "denied" the opposite. Finally,
no page a caller can see offers a form or htmx action that the matrix denies them.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import fastapi.routing as fr
import pytest
from fastapi.testclient import TestClient

from server.db import session_scope
from server.models import Experimenter
from server.services import membership
from server.services.accounts import create_experimenter
from tests.server.conftest import API, bearer, make_server

ROLES = ("anonymous", "participant", "nonmember", "member", "owner", "admin")
LEVEL_RANK = {"user": 0, "member": 1, "owner": 2, "admin": 3}
PASSWORD = "matrix password 1"


def _calls(dependant, out: set[str]) -> set[str]:
    for d in dependant.dependencies:
        out.add(getattr(d.call, "__name__", ""))
        _calls(d, out)
    return out


def routes(app) -> Iterator[tuple[str, str, object]]:
    """(method, full path, RouteContext) of every API route and dashboard page."""
    for ctx in fr.iter_route_contexts(app.router.routes):
        if not hasattr(ctx.route, "dependant"):
            continue
        for method in sorted(ctx.methods or ()):
            if method != "HEAD":
                yield method, ctx.path, ctx


def rest_expected(method: str, path: str, ctx, role: str) -> bool:
    deps = _calls(ctx.route.dependant, set())
    if "_principal" not in deps:
        return True  # public: login, layouts, questionnaires, health
    if role == "anonymous":
        return False
    if role == "participant":
        return "_experimenter" not in deps
    if role in ("owner", "admin"):
        return True
    names = re.findall(r"{(\w+)}", path)
    of_study = any(n.endswith("_id") and membership.known_param(n) for n in names)
    if role == "nonmember":
        return not of_study
    return not (of_study and membership.needs_owner(method, path))  # member


def page_expected(level: str, role: str) -> bool:
    if level == "public":
        return True
    if role in ("anonymous", "participant"):
        return False
    have = {"nonmember": 0, "member": 1, "owner": 2, "admin": 3}[role]
    if level == "admin":
        return role == "admin"
    if role == "nonmember":
        return level == "user"
    return have >= LEVEL_RANK[level]


@pytest.fixture(scope="module")
def world(tmp_path_factory, strokes):
    srv = make_server(tmp_path_factory.mktemp("matrix") / "data", strokes)  # alice: the owner
    study = srv.study()
    p = srv.participant(study["id"])
    ids = srv.populate(p)
    with session_scope(srv.settings.db_url) as db:
        for name in ("nick", "mia", "ada"):
            create_experimenter(db, username=name, password=PASSWORD)
        membership.set_admin(db, username="ada", admin=True)
        alice = db.query(Experimenter).filter_by(username="alice").one()
        membership.set_member(db, by=alice, study_id=study["id"], username="mia",
                              role="member")
    yield srv, study, p, ids
    srv.client.close()


def _login(srv, username: str, password: str) -> tuple[dict, TestClient, str]:
    """A bearer header and a dashboard client signed in (with its CSRF token)."""
    r = srv.client.post(f"{API}/auth/login", json={"username": username, "password": password})
    assert r.status_code == 200, r.text
    headers = bearer(r.json()["token"])
    c = TestClient(srv.client.app, raise_server_exceptions=False)
    page = c.get("/login")
    token = re.search(r'name="csrf" value="([^"]+)"', page.text).group(1)
    r = c.post("/login", data={"username": username, "password": password, "csrf": token},
               follow_redirects=False)
    assert r.status_code == 303, r.text
    csrf = re.search(r'name="csrf" value="([^"]+)"', c.get("/").text).group(1)
    return headers, c, csrf


def _fill(path: str, srv, study, p, ids) -> str:
    values = {"study_id": study["id"], "participant_id": p.id, "demo_id": ids["demo"],
              "demonstration_id": ids["demo"], "job_id": ids["job"],
              "training_job_id": ids["job"], "policy_id": ids["policy"],
              "session_id": ids["session"], "name": "corridor", "table": "answers-long"}
    if "/figures/" in path:
        values["name"] = "likert-demo_interface"
    if "/files/" in path or "/download/" in path and "policies" in path:
        values["name"] = "onnx"
    if "/download/" in path and "studies" in path:
        values["name"] = "answers-long.csv"

    def sub(m: re.Match) -> str:
        assert m.group(1) in values, f"no value for path parameter {m.group(1)} in {path}"
        return str(values[m.group(1)])
    return re.sub(r"{(\w+)}", sub, path)


def _denied(r) -> bool:
    # a page's "sign in first" is a redirect to /login?next=... (sign-out's is to /login)
    return r.status_code in (401, 403) or (
        r.status_code in (302, 303, 307)
        and r.headers.get("location", "").startswith("/login?next="))


def test_every_path_parameter_leads_to_a_study_or_is_no_record(world) -> None:
    srv = world[0]
    for _, path, _ctx in routes(srv.client.app):
        for name in re.findall(r"{(\w+)}", path):
            assert not name.endswith("_id") or membership.known_param(name), (
                f"{path}: {name} is not traced to a study, so membership cannot be checked")


def test_auth_matrix(world) -> None:
    srv, study, p, ids = world
    app = srv.client.app
    anon = TestClient(app, raise_server_exceptions=False)
    callers: dict[str, tuple[dict, TestClient, str]] = {
        "anonymous": ({}, anon, ""), "participant": (p.headers, anon, "")}
    for role, user in (("nonmember", "nick"), ("member", "mia"), ("admin", "ada")):
        callers[role] = _login(srv, user, PASSWORD)
    callers["owner"] = _login(srv, srv.username, srv.password)
    wrong: list[str] = []
    checked = 0
    for role in ROLES:  # the participant first: later experimenter actions reissue invites
        headers, client, csrf = callers[role]
        for method, path, ctx in routes(app):
            level = getattr(ctx.endpoint, "access", None)
            rest = path.startswith(API)
            if not rest and level is None:
                continue  # docs, health: public by design, no data
            if (method, path) == ("POST", "/login"):
                continue  # no authorisation to pass; tests/dashboard/test_pages.py signs in
            url = _fill(path, srv, study, p, ids)
            if rest and method == "DELETE":  # destructive: a fresh participant each time
                url = _fill(path, srv, study, srv.participant(study["id"]), ids)
            if path in (f"{API}/auth/logout", "/logout") and role not in ("anonymous",
                                                                          "participant"):
                headers_, client_, csrf_ = _login(srv, *(
                    (srv.username, srv.password) if role == "owner" else
                    ({"nonmember": "nick", "member": "mia", "admin": "ada"}[role], PASSWORD)))
            else:
                headers_, client_, csrf_ = headers, client, csrf
            if rest:
                kw = {"json": {}} if method in ("POST", "PUT", "PATCH") else {}
                r = anon.request(method, url, headers=headers_, **kw)
                expected = rest_expected(method, path, ctx, role)
            else:
                kw = {"data": {"csrf": csrf_}} if method == "POST" else {}
                r = client_.request(method, url, headers=headers_ if role == "participant"
                                    else {}, follow_redirects=False, **kw)
                expected = page_expected(level, role)
            checked += 1
            assert r.status_code < 500, f"{role} {method} {url}: {r.status_code} {r.text[:300]}"
            if _denied(r) == expected:
                wrong.append(f"{role:11s} {method:6s} {path}: {r.status_code} "
                             f"(expected {'allowed' if expected else 'denied'}) {r.text[:120]}")
    assert not wrong, "\n".join(wrong)
    assert checked > 6 * 70  # every route of the table, for every caller


def test_no_page_offers_an_action_the_role_cannot_perform(world) -> None:
    srv, study, p, ids = world
    app = srv.client.app
    table = [(m, path, ctx) for m, path, ctx in routes(app)
             if getattr(ctx.endpoint, "access", None)]

    def route_of(method: str, url: str):
        for m, path, ctx in table:
            pattern = "^" + re.sub(r"{\w+}", r"[^/]+", path) + "$"
            if m == method and re.match(pattern, url.split("?")[0]):
                return ctx.endpoint.access
        raise AssertionError(f"a page offers {method} {url}, which no route serves")

    pages = ["/", f"/studies/{study['id']}", f"/participants/{p.id}",
             f"/studies/{study['id']}/results", "/operations", "/accounts"]
    offered: dict[str, set[str]] = {}
    for role, user in (("nonmember", "nick"), ("member", "mia"), ("owner", "alice"),
                       ("admin", "ada")):
        _, client, _ = _login(srv, user, srv.password if user == "alice" else PASSWORD)
        offered[role] = set()
        for url in pages:
            r = client.get(url, follow_redirects=False)
            if r.status_code != 200:
                assert r.status_code == 403, f"{role} GET {url}: {r.status_code}"
                continue
            html = r.text
            actions = re.findall(r'<form method="post" action="([^"]+)"', html)
            actions += re.findall(r'hx-post="([^"]+)"', html)
            for action in actions:
                level = route_of("POST", action)
                offered[role].add(re.sub(r"\d+", "N", action))
                assert page_expected(level, role), (
                    f"{url} offers {role} the action {action} ({level} only)")
    # the owner-only actions are offered to owners and admins, and hidden from members
    assert "/participants/N/withdraw" in offered["owner"]
    assert "/participants/N/withdraw" in offered["admin"]
    assert "/participants/N/withdraw" not in offered["member"]
    assert "/accounts" in offered["admin"] and "/accounts" not in offered["owner"]
