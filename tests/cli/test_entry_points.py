"""Every way in: python -m bayescrash COMMAND, the old module entry points, the API."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import bayescrash
from bayescrash.cli.concealed import main as concealed_main
from bayescrash.cli.main import main


@pytest.mark.parametrize(
    "argv, text",
    [
        (["-m", "bayescrash", "--help"], "commands:"),
        (["-m", "bayescrash", "study", "--help"], "SET_DIR"),
        (["-m", "bayescrash.study", "--help"], "python -m bayescrash.study"),
        (["-m", "bayescrash.calibrate", "--help"], "--prior"),
        (["-m", "bayescrash.diagnose", "--help"], "--channel"),
    ],
)
def test_module_entry_points(argv, text):
    done = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert text in done.stdout


def test_dispatcher_exit_codes(capsys):
    assert main(["--version"]) == 0 and bayescrash.__version__ in capsys.readouterr().out
    assert main([]) == 2
    assert main(["nonsense"]) == 2 and "unknown command" in capsys.readouterr().err
    assert main(["study", "no_such_study"]) == 2


def test_concealed_takes_the_set_folder(tmp_path, capsys):
    assert concealed_main([str(tmp_path / "missing")]) == 2
    assert "no such folder" in capsys.readouterr().err
    (tmp_path / "a.csv").write_text("time_s,accel_mps2\n")
    (tmp_path / "a.json").write_text("{}")
    # no truth sidecar: nothing to score
    assert main(["study", "concealed", str(tmp_path)]) == 2
    assert "truth.json" in capsys.readouterr().err
    assert main(["study", "damping", str(tmp_path)]) == 2  # SET_DIR is for concealed only


def test_public_api():
    expected = {"load_recording", "calibrate", "diagnose", "run_study", "CrashModel", "Vehicle",
                "get_design", "BayescrashError", "BayescrashInputError", "RecordingError",
                "ConvergenceWarning"}  # fmt: skip
    assert expected <= set(bayescrash.__all__)
    assert all(hasattr(bayescrash, name) for name in bayescrash.__all__)
    assert callable(bayescrash.calibrate) and callable(bayescrash.diagnose)
    with pytest.raises(ImportError, match="entry module"):
        importlib.import_module("bayescrash.calibrate")
    assert callable(bayescrash.calibrate)  # still the function


def test_every_exception_lives_in_errors():
    import ast
    from pathlib import Path

    root = Path(bayescrash.__file__).parent
    bad = []
    for path in root.rglob("*.py"):
        if path.name == "errors.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases = {getattr(b, "id", getattr(b, "attr", "")) for b in node.bases}
                if any(b.endswith(("Error", "Exception", "Warning")) for b in bases):
                    bad.append(f"{path.relative_to(root)}:{node.name}")
    assert bad == []


@pytest.mark.parametrize("argv", [["study", "concealed"], ["concealed"]])
def test_concealed_passes_the_contact_bound_on(argv, tmp_path, monkeypatch, capsys):
    """``--contact-bound`` reaches the study runner from both ways in; off without it."""
    import bayescrash.diagnosis.concealed as concealed
    from bayescrash.errors import BayescrashInputError

    seen = []

    def capture(*args, **kwargs):
        seen.append(kwargs["contact_bound"])
        raise BayescrashInputError("captured")

    monkeypatch.setattr(concealed, "run_concealed", capture)
    out = ["--out", str(tmp_path / "out")]
    assert main([*argv, str(tmp_path), "--contact-bound", *out]) == 2
    assert main([*argv, str(tmp_path), *out]) == 2
    assert seen == [True, False] and "captured" in capsys.readouterr().err
