"""The safety case's table names only modules, functions and tests that exist, and its report
marks a function implemented only with a passing test and a measured figure."""

import ast
from pathlib import Path

import pytest

from teleforce.lab.faults import FAULTS
from teleforce.safety import report
from teleforce.safety.case import FUNCTIONS, HAZARDS

ROOT = Path(__file__).resolve().parent.parent


def _definition(path: Path, names: list[str]) -> ast.AST | None:
    """The class or function ``names`` (outermost first) defined in the file, found in its syntax tree."""
    node, scope = None, ast.parse(path.read_text()).body
    for part in names:
        node = next((n for n in scope if isinstance(n, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                     and n.name == part), None)
        if node is None:
            return None
        scope = node.body
    return node


def _defined(path: Path, qualname: str) -> bool:
    return _definition(path, qualname.split(".")) is not None


def _test_def(test_id: str) -> ast.FunctionDef | None:
    path, *parts = test_id.split("::")
    node = _definition(ROOT / path, parts)
    return node if isinstance(node, ast.FunctionDef) else None


@pytest.mark.parametrize("f", FUNCTIONS, ids=lambda f: f.id)
def test_every_reference_of_a_safety_function_exists(f):
    for ref in f.implemented_in:
        path, _, qualname = ref.partition("::")
        assert (ROOT / path).is_file(), f"{f.id}: no module {path}"
        assert not qualname or _defined(ROOT / path, qualname), f"{f.id}: {path} defines no {qualname}"
    assert f.tests and f.figures, f"{f.id} needs at least one test and one figure"
    for t in f.tests:
        assert t.startswith("tests/test_") and (ROOT / t.split("::")[0]).is_file(), f"{f.id}: no test file for {t}"
        assert _test_def(t) is not None and _test_def(t).name.startswith("test_"), f"{f.id}: no test {t}"
    assert set(f.hazards) <= {h.id for h in HAZARDS}, f.id


@pytest.mark.parametrize("f", FUNCTIONS, ids=lambda f: f.id)
def test_every_figure_names_evidence_the_report_gathers(f):
    kinds = {k.name for k in FAULTS} | {"latched", "station"}
    for key in f.figures:
        source, _, what = key.partition(":")
        if source == "campaign":
            assert what in kinds, f"{f.id}: the fault campaign has no kind {what}"
        elif source == "test":
            node = _test_def(what)
            assert what in f.tests and node is not None, f"{f.id}: {what} is not one of its tests"
            assert "record_property" in {a.arg for a in node.args.args}, f"{f.id}: {what} records no figure"
        else:
            assert key in ("paper:foam", "latency:guard"), f"{f.id}: unknown figure source {key}"


def test_every_hazard_has_a_safety_function_and_ids_are_unique():
    assert len({f.id for f in FUNCTIONS}) == len(FUNCTIONS) and len({h.id for h in HAZARDS}) == len(HAZARDS)
    for h in HAZARDS:
        assert any(h.id in f.hazards for f in FUNCTIONS), f"{h.id} {h.name} has no safety function"


def _junit(tmp_path, cases):
    body = "".join(f'<testcase classname="{c}" name="{n}">{extra}</testcase>' for c, n, extra in cases)
    path = tmp_path / "t.xml"
    path.write_text(f'<?xml version="1.0"?><testsuites><testsuite>{body}</testsuite></testsuites>')
    return path


def test_junit_outcomes_need_every_parametrised_case_to_pass(tmp_path):
    estop = "tests/test_failsafe.py::test_estop_neutral_within_a_period_and_latched"
    slave = "tests/test_failsafe.py::test_slave_dies_or_freezes_and_the_valve_drivers_go_neutral"
    latch = "tests/test_safety.py::TestLatch::test_any_fault_stops_and_latches_until_re_enable_at_centre"
    props = ('<properties><property name="what" value="e-stop"/><property name="median_ms" value="4.1"/>'
             '<property name="max_ms" value="6.0"/><property name="bound_ms" value="25"/>'
             '<property name="trials" value="3"/></properties>')
    path = _junit(tmp_path, [
        ("tests.test_failsafe", "test_estop_neutral_within_a_period_and_latched", props),
        ("tests.test_failsafe", "test_slave_dies_or_freezes_and_the_valve_drivers_go_neutral[Signals.SIGKILL]", ""),
        ("tests.test_failsafe", "test_slave_dies_or_freezes_and_the_valve_drivers_go_neutral[Signals.SIGSTOP]",
         '<failure message="late"/>'),
        ("tests.test_safety.TestLatch", "test_any_fault_stops_and_latches_until_re_enable_at_centre",
         '<skipped message="no"/>')])
    out = report.read_junit(path)
    assert out[estop].outcome == "passed" and out[slave].outcome == "failed" and out[latch].outcome == "skipped"
    assert out["tests/test_fuzz.py::test_fuzz_message_decoder"].outcome == "missing"
    figs = report.test_figures(out)
    assert figs[f"test:{estop}"].ok and "median 4.1 ms" in figs[f"test:{estop}"].text


def test_a_function_is_implemented_only_with_passing_tests_and_measured_figures():
    f = next(f for f in FUNCTIONS if f.id == "SF4")
    passed = {t: report.TestOutcome("passed", {}) for t in f.tests}
    figures = {k: report.Figure("measured", True) for k in f.figures}
    assert report.status(f, passed, figures) == (True, "")
    failed = dict(passed, **{f.tests[0]: report.TestOutcome("failed", {})})
    assert report.status(f, failed, figures)[0] is False
    assert report.status(f, passed, {})[0] is False
    assert report.status(f, passed, dict(figures, **{f.figures[0]: report.Figure("late", False)}))[0] is False
    table, rows = report.render(failed, figures, "here", "now")
    row = next(r for r in rows if r["id"] == "SF4")
    assert not row["implemented"] and "failed" in row["missing"] and "**not shown**" in table


def test_campaign_figures_carry_bounds_latching_and_the_station(tmp_path):
    body = {"faults": {
        "slave_kill": {"bound_ms": 70.0, "times_ms": [50.0, 55.0], "median_ms": 52.5, "max_ms": 55.0,
                       "latched_until_reenable": True, "latched_trials": 2, "passed": True, "notes": [],
                       "station_stale_ms": {"times_ms": [101.0, 103.0]}},
        "link_cut": {"bound_ms": 150.0, "times_ms": [104.0], "median_ms": 104.0, "max_ms": 104.0,
                     "latched_until_reenable": False, "latched_trials": 0, "passed": False, "notes": []},
        "second_master": {"bound_ms": None, "trials": 3, "passed": True, "notes": []}}}
    figs = report.campaign_figures(body)
    assert figs["campaign:slave_kill"].ok and not figs["campaign:link_cut"].ok
    assert not figs["campaign:latched"].ok and "2/3" in figs["campaign:latched"].text
    assert figs["campaign:station"].ok and "103.0" in figs["campaign:station"].text
    assert figs["campaign:second_master"].ok and "3/3" in figs["campaign:second_master"].text


def test_the_document_holds_the_generated_table_and_says_it_is_not_certified(tmp_path):
    doc = (ROOT / "docs" / "safety.md").read_text()
    assert report.BEGIN in doc and report.END in doc
    table = doc.split(report.BEGIN)[1].split(report.END)[0]
    for f in FUNCTIONS:
        assert f"| {f.id} |" in table, f.id
    assert "not certified" in doc
    copy = tmp_path / "safety.md"
    copy.write_text(doc)
    report.update_docs(copy, "| new |\n")
    assert "| new |" in copy.read_text() and copy.read_text().count(report.BEGIN) == 1


def test_the_documents_hazard_table_matches_the_case():
    doc = (ROOT / "docs" / "safety.md").read_text()
    for h in HAZARDS:
        row = next((line for line in doc.splitlines() if line.startswith(f"| {h.id} | {h.name} |")), None)
        assert row is not None, f"docs/safety.md has no row for {h.id} {h.name}"
        listed = row.rstrip(" |").rsplit("|", 1)[1].strip()
        assert listed == ", ".join(f.id for f in FUNCTIONS if h.id in f.hazards), (h.id, listed)
