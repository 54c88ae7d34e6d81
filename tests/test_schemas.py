"""Every ``--json`` document, every batch result line and the trajectory JSON, as real runs
write them, validate against their JSON Schema in docs/schemas/; the schemas are valid and
refuse what they should (a missing field, an unknown one, a wrong status)."""

from __future__ import annotations

import json
import pathlib
from typing import Any

import pytest
from jsonschema import Draft202012Validator
from referencing import Registry, Resource

from needleplan.cli import main

REPO = pathlib.Path(__file__).resolve().parents[1]
SCHEMAS = REPO / "docs" / "schemas"
BASE = "https://needleplan.example/schemas/"


def _registry() -> Registry:
    resources = []
    for p in sorted(SCHEMAS.glob("*.schema.json")):
        doc = json.loads(p.read_text())
        resources.append((doc["$id"], Resource.from_contents(doc)))
    return Registry().with_resources(resources)


REGISTRY = _registry()


def validator(name: str) -> Draft202012Validator:
    doc = json.loads((SCHEMAS / f"{name}.schema.json").read_text())
    return Draft202012Validator(doc, registry=REGISTRY)


def check(name: str, doc: Any) -> None:
    """Fail with every validation error of ``doc`` against schema ``name``."""
    errors = sorted(validator(name).iter_errors(doc), key=lambda e: list(e.absolute_path))
    assert not errors, "\n".join(f"{list(e.absolute_path)}: {e.message}" for e in errors)


def cli_json(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict[str, Any]]:
    capsys.readouterr()
    code = main([*argv, "--json"])
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_every_schema_is_valid_and_has_its_id() -> None:
    names = sorted(p.name for p in SCHEMAS.glob("*.schema.json"))
    assert names == sorted(f"{n}.schema.json" for n in ("definitions", "ik", "fk", "workspace", "plan", "insert",
                                                          "verify", "batch", "batch-result", "joint-trajectory",
                                                          "retime", "stop"))
    for n in names:
        doc = json.loads((SCHEMAS / n).read_text())
        Draft202012Validator.check_schema(doc)
        assert doc["$id"] == BASE + n


CASES = {
    # name: (argv, exit code, status)
    "ik ok": (["ik", "60,60,30"], 0, "ok"),
    "ik refused": (["ik", "400,0,0"], 3, "refused"),
    "ik invalid": (["ik", "1,2"], 2, "invalid"),
    "fk ok": (["fk", "163.5579,39.0496,-104.6622"], 0, "ok"),
    "fk refused": (["fk", "-90,10,-45"], 3, "refused"),
    "workspace ok": (["workspace", "--grid", "-100:100:20", "--phi", "0", "20"], 0, "ok"),
    "workspace mode": (["workspace", "--grid", "-100:100:20", "--mode", "+++"], 0, "ok"),
    "workspace invalid": (["workspace", "--grid", "0:1:0"], 2, "invalid"),
    "plan ok": (["plan", "--from", "0,0,0", "--to", "30,20,10"], 0, "ok"),
    "plan time": (["plan", "--from", "0,0,0", "--to", "30,20,10", "--objective", "time"], 0, "ok"),
    "plan refused": (["plan", "--from", "0,0,0", "--to", "400,0,0"], 3, "refused"),
    "plan invalid": (["plan", "--from", "0,0", "--to", "1,2,3"], 2, "invalid"),
    "plan usage": (["plan", "--to", "1,2,3"], 2, "invalid"),
    "insert ok": (["insert", "--target", "0,50", "--entry-segment", "-30,0:30,0", "--avoid", "-300,200,4"], 0, "ok"),
    "insert refused": (["insert", "--target", "400,0", "--entry", "390,-10"], 3, "refused"),
    "insert invalid": (["insert", "--target", "10,40"], 2, "invalid"),
}


@pytest.mark.parametrize(("argv", "code", "status"), [
    (["retime", "{plan}", "--velocity-scaling", "0.5"], 0, "ok"),
    (["retime", "{plan}", "--velocity-scaling", "2"], 2, "invalid"),
    (["stop", "{plan}", "--at", "0.5"], 0, "ok"),
    (["stop", "{plan}", "--at", "99"], 2, "invalid"),
])
def test_retime_and_stop_documents_validate(argv: list[str], code: int, status: str, tmp_path: pathlib.Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    plan = tmp_path / "p.json"
    assert main(["plan", "--from", "0,0,0", "--to", "30,20,10", "--save-plan", str(plan)]) == 0
    rc, doc = cli_json(capsys, *(a.replace("{plan}", str(plan)) for a in argv))
    assert rc == code and doc["status"] == status
    check(argv[0], doc)


@pytest.mark.parametrize("case", sorted(CASES))
def test_command_documents_validate(case: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv, code, status = CASES[case]
    rc, doc = cli_json(capsys, *argv)
    assert rc == code
    assert doc["schema_version"] == 1 and doc["status"] == status
    check(argv[0], doc)


def test_usage_error_without_a_command_is_an_invalid_document(capsys: pytest.CaptureFixture[str]) -> None:
    rc, doc = cli_json(capsys, "no-such-command")
    assert rc == 2 and doc["status"] == "invalid" and doc["command"] is None
    check("plan", doc)                                   # the shared invalid form


def test_verify_documents_validate(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "t.csv"
    assert main(["plan", "--from", "0,0,0", "--to", "30,20,10", "--out", str(csv)]) == 0
    rc, doc = cli_json(capsys, "verify", str(csv))
    assert rc == 0 and doc["valid"] is True
    check("verify", doc)
    lines = csv.read_text().splitlines()
    bad = lines[:-1] + [",".join(["99"] * len(lines[0].split(",")))]       # the last row jumps away
    (tmp_path / "bad.csv").write_text("\n".join(bad) + "\n")
    rc, doc = cli_json(capsys, "verify", str(tmp_path / "bad.csv"))
    assert rc == 3 and doc["status"] == "refused" and doc["valid"] is False
    check("verify", doc)
    rc, doc = cli_json(capsys, "verify", str(tmp_path / "missing.csv"))
    assert rc == 2 and doc["status"] == "invalid"
    check("verify", doc)


def test_trajectory_json_validates(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "t.json"
    assert main(["plan", "--from", "0,0,0", "--to", "30,20,10", "--trajectory-json", str(out)]) == 0
    check("joint-trajectory", json.loads(out.read_text()))
    out2 = tmp_path / "i.json"
    assert main(["insert", "--target", "10,40", "--entry", "0,0", "--retract", "--trajectory-json", str(out2)]) == 0
    check("joint-trajectory", json.loads(out2.read_text()))


def test_batch_documents_validate(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    reqs = tmp_path / "r.jsonl"
    reqs.write_text('{"from": [0, 0, 0], "to": [30, 20, 10], "id": 7}\n{"from": [0, 0, 0], "to": [400, 0, 0]}\n'
                    '{"from": [0, 0, 0], "to": [1, 2], "id": "short"}\n')
    rc, doc = cli_json(capsys, "batch", str(reqs), "--out-dir", str(tmp_path / "out"), "--workers", "1")
    assert rc == 3 and doc["status"] == "refused"
    check("batch", doc)
    lines = [json.loads(x) for x in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    assert [x["status"] for x in lines] == ["ok", "refused", "invalid"]
    assert lines[0]["id"] == 7 and lines[2]["id"] == "short"             # an invalid line keeps its id
    for x in lines:
        check("batch-result", x)
    reqs.write_text('{"from": [0, 0, 0], "to": [30, 20, 10]}\n')
    rc, doc = cli_json(capsys, "batch", str(reqs), "--out-dir", str(tmp_path / "out"), "--workers", "1")
    assert rc == 0 and doc["status"] == "ok"
    check("batch", doc)
    rc, doc = cli_json(capsys, "batch", str(tmp_path / "missing.jsonl"), "--out-dir", str(tmp_path / "out"))
    assert rc == 2
    check("batch", doc)


def test_the_schemas_refuse_what_they_should(capsys: pytest.CaptureFixture[str]) -> None:
    _, doc = cli_json(capsys, "plan", "--from", "0,0,0", "--to", "30,20,10")
    for broken in ({**doc, "surprise": 1},                                   # an undocumented field
                   {k: v for k, v in doc.items() if k != "duration_s"},       # a missing one
                   {**doc, "status": "done"},                                 # a status outside the three
                   {**doc, "min_reach_margin_mm": min(doc["min_reach_margin_mm"])},   # the old scalar shape
                   {**doc, "schema_version": 2}):
        assert list(validator("plan").iter_errors(broken)), broken
