"""The learned-vs-hand-tuned notebook: it ships executed, regenerates by `ioc dev notebook`, uses `import ioc` only."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import nbformat

from ioc.study.notebook import code_digest

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "notebooks" / "learned_vs_hand_tuned.ipynb"
# A budget that executes every cell in minutes: the fits do not converge, so nothing of theirs is cached.
TINY = {"method": "both", "max_solves": 4, "inner_iterations": 3, "final_iterations": 3,
        "reconstruction_iterations": 3, "single_level_iterations": 2, "single_level_fddp_iterations": 3,
        "ipopt_finish": False}


def _code_cells(nb) -> list:
    return [c for c in nb.cells if c.cell_type == "code"]


def _printed(nb) -> str:
    return "".join(o.get("text", "") for c in _code_cells(nb) for o in c.get("outputs", []))


def _images(nb) -> int:
    return sum("image/png" in o.get("data", {}) for c in _code_cells(nb) for o in c.get("outputs", []))


def test_ioc_dev_notebook_executes_the_notebook_and_says_which_run_it_shows(tmp_path) -> None:
    before = NOTEBOOK.read_bytes()
    out = tmp_path / "nb" / "executed.ipynb"
    command = [sys.executable, "-m", "ioc", "dev", "notebook", "--subjects", "s02", "--options", json.dumps(TINY),
               "--out", str(out)]
    res = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 0, res.stderr[-3000:]
    assert NOTEBOOK.read_bytes() == before  # --out elsewhere leaves the shipped copy alone
    nb = nbformat.read(out, as_version=4)
    code = _code_cells(nb)
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]
    printed = _printed(nb)
    assert "Subjects s02: the normal trial fitted, the fast trial unseen" in printed
    assert '"max_solves": 4' in printed and "Fits (method both): every final solve converged on 0 of 1" in printed
    assert "beat the hand-tuned ones on" in printed
    assert all(f"{label}\n" in printed for label in ("KKT", "single-level", "KKT per phase"))
    assert "KKT + bilevel\n  the fits above\n" in printed  # ioc fit's default: the fits of the first cell
    # The tiny budget converges nothing, so every fit is computed by this run and said to be.
    assert "computed now" in printed and "read from the cache, computed" not in printed
    assert "min of fitting in all: 4 computed by this run, 0 read from the cache." in printed
    assert _images(nb) == 3  # the weights, the gaits, the estimators
    assert "| rotation | simulation (deg)" in json.dumps([o for c in code for o in c.outputs])
    first = next(c for c in nb.cells if c.cell_type == "markdown").source
    record = first[first.index("<!-- ioc dev notebook: begin -->"):]
    assert "ioc dev notebook --subjects s02 --options" in record and f"--out {out}" in record
    assert datetime.now(timezone.utc).strftime("%Y-%m-%d") in record and "1 subject, s02;" in record
    assert '"max_solves": 4' in record and "estimators KKT, KKT + bilevel, single-level, KKT per phase" in record
    assert nb.metadata["ioc"]["executed_code_sha256"] == code_digest(nb)
    assert record.count("<!-- ioc dev notebook: begin -->") == 1 and record.rstrip().endswith("end -->")
    assert f"wrote {out}" in res.stderr and "3 figures" in res.stderr


def test_the_shipped_notebook_has_the_outputs_of_one_run() -> None:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = _code_cells(nb)
    # Executed top to bottom in one kernel, every cell with something to show, no cell failed.
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    assert all(c.outputs for c in code)
    # A code cell edited since the run would show outputs its code no longer makes.
    assert nb.metadata["ioc"]["executed_code_sha256"] == code_digest(nb), "rerun `ioc dev notebook`"
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]
    assert _images(nb) >= 3
    first = next(c for c in nb.cells if c.cell_type == "markdown").source
    assert "<!-- ioc dev notebook: begin -->" in first and "`ioc dev notebook" in first
    subjects = _printed(nb).split("\n", 1)[0].removeprefix("Subjects ").split(":")[0]
    assert subjects and subjects in first  # the record names the subjects the run printed
    assert NOTEBOOK.stat().st_size < 2_000_000


def _ioc_names(tree: ast.AST) -> set[str]:
    return {n.attr for n in ast.walk(tree)
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "ioc"}


def test_the_notebook_imports_nothing_of_the_toolkit_but_ioc_and_uses_only_its_public_names() -> None:
    import ioc

    nb = nbformat.read(NOTEBOOK, as_version=4)
    used = set()
    for cell in _code_cells(nb):
        tree = ast.parse(cell.source)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert (node.module or "").split(".")[0] not in ("ioc", "forward"), ast.unparse(node)
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    top = alias.name.split(".")[0]
                    assert top not in ("ioc", "forward") or (alias.name == "ioc" and alias.asname is None), \
                        ast.unparse(node)
            elif isinstance(node, (ast.Name, ast.arg)) and isinstance(getattr(node, "ctx", None), ast.Store):
                assert node.id != "ioc", "the notebook rebinds ioc"
        used |= _ioc_names(tree)
    assert used and not used - set(ioc.__all__), sorted(used - set(ioc.__all__))


def test_the_notebook_and_the_command_name_the_same_estimators() -> None:
    from ioc.study.notebook import VARIANTS

    nb = nbformat.read(NOTEBOOK, as_version=4)
    cell = next(c for c in _code_cells(nb) if c.source.startswith("VARIANTS = "))
    assign = ast.parse(cell.source).body[0]
    notebook = {k: label for k, (label, _) in ast.literal_eval(assign.value).items()}
    assert notebook == VARIANTS


def test_without_nbclient_the_command_says_what_to_install(tmp_path) -> None:
    code = ("import sys; sys.modules['nbclient'] = None\n"
            "from ioc.cli.main import main\n"
            f"sys.exit(main(['dev', 'notebook', '--subjects', 's02', '--out', {str(tmp_path / 'nb.ipynb')!r}]))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 2, res.stderr
    assert 'nbclient is not installed: pip install -e ".[test]"' in res.stderr
    assert not (tmp_path / "nb.ipynb").exists()
