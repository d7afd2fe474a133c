"""Missing sandbox protections are said at start-up and in results; simulated here by leaving them out.

``pool.SIMULATE_MISSING`` makes workers started afterwards skip those protections, as on a machine
without Landlock or (macOS) without an enforced RLIMIT_AS; the workers' own probes then find them
missing, which is what the start-up log line, check-field and set_field report.
"""

import json
import logging
import sys

import numpy as np
import pytest

from pvfx_mcp.cli import main
from pvfx_mcp.executor import FieldExecutor, compile_field
from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor import pool as P

from .conftest import synthetic_points

SIMULATED = frozenset({"landlock", "rlimit_as"})


@pytest.fixture
def missing(monkeypatch):
    monkeypatch.setattr(P, "SIMULATE_MISSING", SIMULATED)


def test_every_protection_holds_here_unless_left_out():
    with FieldExecutor(workers=1) as ex:
        got = ex.protections()
    assert set(got) == set(C.PROTECTIONS)
    if sys.platform.startswith("linux"):  # what Linux always enforces (Landlock depends on the kernel)
        assert got["rlimit_as"] and got["rlimit_fsize"] and got["alloc_cap"], got


def test_missing_protections_are_logged_at_start_up_and_reported(missing, caplog):
    with caplog.at_level(logging.INFO, logger="pvfx_mcp.executor"):
        with FieldExecutor(workers=1) as ex:
            assert ex.missing_protections() == ["landlock", "rlimit_as"]
            note = ex.protections_note()
            # the fields still run, under the protections that remain
            xyz, rgb, alpha = synthetic_points(100)
            [fr] = ex.evaluate(compile_field("def centers(t, xyz, ctx):\n    return xyz + t\n"),
                               xyz, rgb, alpha, [1.0], 4.0, 7)
            np.testing.assert_allclose(fr["centers"], xyz + 1.0)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert any("Landlock" in m and "RLIMIT_AS" in m for m in warnings), warnings
    assert "Landlock" in note and "macOS" in note and "validator" in note


def test_check_field_reports_them(missing, tmp_path, capsys):
    f = tmp_path / "f.py"
    f.write_text("def centers(t, xyz, ctx):\n    return xyz + t\n")
    assert main(["check-field", str(f), "--n", "100", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["outcome"] == "OK" and out["protections"]["missing"] == ["landlock", "rlimit_as"]
    assert "Landlock" in out["protections"]["note"]
    assert main(["check-field", str(f), "--n", "100"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("OK") and "NOTE: field sandbox protections missing" in text


def test_check_field_reports_none_missing_where_none_is(tmp_path, capsys):
    f = tmp_path / "f.py"
    f.write_text("def centers(t, xyz, ctx):\n    return xyz + t\n")
    main(["check-field", str(f), "--n", "100", "--json"])
    out = json.loads(capsys.readouterr().out)
    if sys.platform.startswith("linux"):  # (Landlock itself may be absent from a CI kernel)
        assert "rlimit_as" not in out["protections"]["missing"], out
