"""`pvfx-mcp check-field`: one outcome per file, JSON form, exit status."""

import json

from pvfx_mcp.cli import main


def test_ok_and_refuse_json(corpus_dir, capsys):
    assert main(["check-field", str(corpus_dir / "benign" / "b03_rainbow_loop.py"), "--n", "2000", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["outcome"] == "OK" and out["line"] is None
    assert main(["check-field", str(corpus_dir / "hostile" / "h22_tofile_dump_save.py"), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["outcome"] == "REFUSE" and out["line"] == 3 and "tofile" in out["message"]


def test_runtime_outcomes_and_text(tmp_path, capsys):
    f = tmp_path / "nan.py"
    f.write_text("def opacities(t, alpha, ctx):\n    return alpha / 0.0 * 0.0\n")
    assert main(["check-field", str(f), "--n", "100", "--t", "1.0", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["outcome"] == "REJECT" and out["function"] == "opacities" and out["t"] == 1.0
    f.write_text("def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 0] += t\n    return out\n")
    assert main(["check-field", str(f), "--n", "100"]) == 0
    assert capsys.readouterr().out.startswith("OK")


def test_missing_file(capsys):
    assert main(["check-field", "/nonexistent/field.py"]) == 2
    assert "no such file" in capsys.readouterr().err
