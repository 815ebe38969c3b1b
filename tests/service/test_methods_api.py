"""The CLI, the API and GET /api/methods offer exactly the registry's methods and RunConfig's
fields (the UI form's side is checked in the browser test, ``tests/frontend``)."""

from __future__ import annotations

import argparse
from typing import Any

from backend.cli import build_parser
from backend.learner.algorithms import ALGORITHMS
from backend.learner.config import Method, RunConfig
from backend.learner.config_schema import leaf_fields
from backend.service.schemas import SERVER_OWNED_FIELDS, TOP_LEVEL_FIELDS

METHODS = sorted(m.value for m in Method)


def _train_parser() -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["train"]


def test_the_cli_has_a_flag_for_every_field_and_every_method() -> None:
    actions = _train_parser()._actions
    flags = {o for a in actions for o in a.option_strings if not o.startswith("--no-")}
    fields = {f.flag for f in leaf_fields(RunConfig)}
    assert flags - {"-h", "--help", "--out", "--config", "--resume", "--quiet"} == fields
    method = next(a for a in actions if "--method" in a.option_strings)
    assert sorted(method.choices or []) == METHODS
    args = _train_parser().parse_args(["--method", "drex-pebble", "--drex.noise-levels", "0", "0.5", "--alpha", "2"])
    from backend.cli import _overrides

    assert _overrides(args) == {"method": "drex-pebble", "drex": {"noise_levels": [0.0, 0.5]}, "ldre": {"alpha": 2.0}}


def test_the_api_schema_and_methods_endpoint_offer_the_registry(api: Any) -> None:
    schema = api.get("/openapi.json").json()["components"]["schemas"]
    body = schema["RunCreate"]["properties"]
    # Besides the settings: a run's name, its instructions, and what it starts from (a run or an
    # uploaded dataset of this service, never a path: RunConfig.init_from is the server's).
    assert set(body) == set(TOP_LEVEL_FIELDS) | {"name", "instructions", "config", "init_from", "init_from_dataset"}
    method_schema = body["method"]
    enum = method_schema.get("enum") or schema[method_schema["$ref"].rsplit("/", 1)[1]]["enum"]
    assert sorted(enum) == METHODS
    out = api.get("/api/methods").json()
    assert sorted(m["name"] for m in out["methods"]) == METHODS
    assert {s["key"] for s in out["common"]} == set(TOP_LEVEL_FIELDS)
    fields = leaf_fields(RunConfig)
    for m in out["methods"]:
        info = ALGORITHMS[Method(m["name"])].info
        want = {f.path for f in fields if f.section in info.sections and f.path not in TOP_LEVEL_FIELDS.values()}
        assert {s["path"] for s in m["settings"]} == want, m["name"]
        assert m["label"] == info.label and m["summary"]
        for s in m["settings"]:  # each with its schema, default and documentation
            assert s["json_schema"]["description"] and "default" in s and not s["top_level"]
            assert s["key"] == s["path"] and s["path"] not in SERVER_OWNED_FIELDS


def test_a_run_of_each_method_can_be_created_and_bad_settings_are_named(api: Any) -> None:
    for m in METHODS:
        r = api.post("/api/runs", json={"task": "button-press", "method": m, "steps": 1000})
        assert r.status_code == 201, (m, r.text)
        assert r.json()["method"] == m
    r = api.post("/api/runs", json={"task": "button-press", "method": "ailp", "query_selection": "disagreement"})
    assert r.status_code == 422 and "query_selection" in r.text
    r = api.post("/api/runs", json={"task": "button-press", "method": "pebble", "config": {"pebble": {"lr": -1}}})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "config", "pebble", "lr"]
    r = api.post("/api/runs", json={"task": "button-press", "method": "bc-pebble", "demos": 0})
    assert r.status_code == 422 and "demos" in r.text
