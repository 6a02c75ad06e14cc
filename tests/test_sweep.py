"""Benchmark sweeps (``lgp_force.output.sweep``): a resumed sweep reuses only results of the same
code."""

from __future__ import annotations

import json

from lgp_force.output.sweep import code_version, run_sweep


def _square(case: dict) -> dict:
    return {"key": case["key"], "value": case["x"] ** 2}


def test_a_sweep_resumes_only_results_of_the_same_code(tmp_path):
    out = tmp_path / "runs.json"
    cases = [{"key": f"k{x}", "x": x} for x in range(3)]
    # a file of other code, with a wrong value for k0: set aside, every case runs again
    out.write_text(json.dumps({"meta": {"code": "some-other-commit"},
                               "results": [{"key": "k0", "value": -1}]}))
    rows, info = run_sweep(_square, cases, out=str(out), workers=1, progress=False)
    assert info.ran == 3 and [r["value"] for r in rows] == [0, 1, 4]
    doc = json.loads(out.read_text())
    assert doc["meta"]["code"] == code_version()
    # the same code: nothing runs again
    _, info = run_sweep(_square, cases, out=str(out), workers=1, progress=False)
    assert info.ran == 0
