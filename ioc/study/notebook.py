"""`ioc dev notebook`: execute notebooks/learned_vs_hand_tuned.ipynb on measured fits and write it with its outputs.

The notebook reads its configuration from environment variables (so that it also runs as it is in
Jupyter); this module sets them for the kernel, executes every cell with nbclient and writes the
executed notebook, with a paragraph in its first cell saying which run produced the outputs.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

from ioc.errors import IocError

if TYPE_CHECKING:
    from nbformat import NotebookNode

NOTEBOOK = "learned_vs_hand_tuned.ipynb"
# The notebook's IOC_NOTEBOOK_VARIANTS keys and the labels its tables and figures use.
VARIANTS = {"kkt": "KKT", "both": "KKT + bilevel", "single-level": "single-level", "kkt-phase": "KKT per phase"}
BEGIN, END = "<!-- ioc dev notebook: begin -->", "<!-- ioc dev notebook: end -->"
INSTALL = 'pip install -e ".[test]"'


class NotebookFailed(Exception):
    """A cell of the notebook raised: the message names the cell and the error."""


def source_notebook() -> Path:
    """The notebook of a source checkout (the wheel does not carry notebooks/)."""
    return Path(__file__).resolve().parents[2] / "notebooks" / NOTEBOOK


def notebook_env(subjects: list[str], options: dict, test_trial: str, variants: list[str]) -> dict[str, str]:
    """The environment variables the notebook reads its configuration from."""
    return {"IOC_NOTEBOOK_SUBJECTS": ",".join(subjects), "IOC_NOTEBOOK_OPTIONS": json.dumps(options),
            "IOC_NOTEBOOK_TEST_TRIAL": test_trial, "IOC_NOTEBOOK_VARIANTS": ",".join(variants)}


def check_configuration(subjects: list[str], options: dict, variants: list[str]) -> None:
    """Refuse, before the kernel starts, what the notebook would fail on: a subject, a fit option, a variant."""
    from ioc.mocap.subjects import get_subject
    from ioc.study.fit_options import FitOptions

    for subject in subjects:
        get_subject(subject)
    try:
        FitOptions(**options)
    except TypeError as exc:
        known = ", ".join(asdict(FitOptions()))
        raise IocError(f"--options: {exc} (the fields of ioc.FitOptions are {known})") from None
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or not variants:
        raise IocError(f"--variants {','.join(variants)}: give some of {', '.join(VARIANTS)}")


def _require_nbclient() -> None:
    import importlib.util

    missing = [m for m in ("nbclient", "nbformat", "ipykernel") if importlib.util.find_spec(m) is None]
    if missing:
        raise IocError(f"ioc dev notebook executes the notebook with nbclient, and {', '.join(missing)} "
                       f"{'is' if len(missing) == 1 else 'are'} not installed: {INSTALL} (the test extra)")


def execute_notebook(source: Path, env: dict[str, str], cwd: Path, timeout: float | None = None,
                     progress: bool = True) -> NotebookNode:
    """Run every cell of the notebook at source in a fresh python3 kernel with env added to its environment."""
    import os

    _require_nbclient()
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    nb = nbformat.read(source, as_version=4)
    code = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"]
    started = time.perf_counter()

    def say(cell_index: int, what: str) -> None:
        if progress and cell_index in code:  # the hooks see the markdown cells too
            print(f"notebook: code cell {code.index(cell_index) + 1}/{len(code)} {what} "
                  f"({time.perf_counter() - started:.0f} s)", file=sys.stderr, flush=True)

    client = NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(cwd)}},
                            on_cell_start=lambda cell, cell_index: say(cell_index, "started"),
                            on_cell_executed=lambda cell, cell_index, execute_reply: say(cell_index, "done"))
    try:
        client.execute(env={**os.environ, **env})
    except CellExecutionError as exc:
        raise NotebookFailed(f"a cell of the notebook raised {exc.ename}: {exc.evalue}") from None
    return nb


def run_paragraph(command: str, subjects: list[str], cohort: str | None, options: dict, test_trial: str,
                  variants: list[str], started: datetime, seconds: float, code: str) -> str:
    """Markdown: which run produced the outputs below (configuration, date, wall time, code, command)."""
    who = f"the {cohort} cohort ({', '.join(subjects)})" if cohort else ", ".join(subjects)
    fitted = f"`{json.dumps(options)}` over the defaults of `ioc.FitOptions`" if options else \
        "the defaults of `ioc.FitOptions` (`ioc fit`'s)"
    return (f"**This copy's outputs** were produced by `{command}` on {started:%Y-%m-%d %H:%M} UTC "
            f"({seconds / 60:.1f} min of execution, one process; {code}): {len(subjects)} "
            f"subject{'s' if len(subjects) > 1 else ''}, {who}; the normal trial fitted, the {test_trial} trial "
            f"unseen; fit options {fitted}; estimators {', '.join(VARIANTS[v] for v in variants)}. Each fit's "
            "line below says whether this run computed it or read it from the cache, and when.")


def code_digest(nb: NotebookNode) -> str:
    """SHA-256 of the code cells' sources: outputs recorded with another digest are stale."""
    import hashlib

    sources = [c.source for c in nb.cells if c.cell_type == "code"]
    return hashlib.sha256(json.dumps(sources).encode()).hexdigest()


def record_run(nb: NotebookNode, paragraph: str) -> None:
    """Put paragraph between the markers of the first markdown cell (after the cell's text if it has none)."""
    cell = next(c for c in nb.cells if c.cell_type == "markdown")
    text = cell.source
    if BEGIN in text and END in text:
        text = text[:text.index(BEGIN)] + text[text.index(END) + len(END):].lstrip("\n")
    cell.source = f"{text.rstrip()}\n\n{BEGIN}\n{paragraph}\n{END}"
    nb.metadata["ioc"] = {"executed_code_sha256": code_digest(nb)}


def regenerate(out: Path, subjects: list[str], options: dict, variants: list[str], cohort: str | None = None,
               test_trial: str = "fast", command: str | None = None, progress: bool = True) -> dict:
    """Execute the source checkout's notebook on this configuration and write it, outputs included, to out."""
    from ioc.provenance import code_version, run_record
    from ioc.storage.atomic import write_file

    _require_nbclient()
    import nbformat

    check_configuration(subjects, options, variants)
    source = source_notebook()
    if not source.is_file():
        raise IocError(f"{source} is missing: the notebook ships with the source checkout, not the wheel; "
                       "run `ioc dev notebook` in a clone of the repository")
    out = Path(out)
    code = code_version()  # before the kernel imports it: a commit made during a long run is not what ran
    started = datetime.now(timezone.utc)
    clock = time.perf_counter()
    # The kernel starts in the notebook's folder, as Jupyter would start it.
    nb = execute_notebook(source, notebook_env(subjects, options, test_trial, variants), source.parent,
                          progress=progress)
    seconds = time.perf_counter() - clock
    command = command or (run_record() or {}).get("command") or "ioc.study.notebook.regenerate (from Python)"
    record_run(nb, run_paragraph(command, subjects, cohort, options, test_trial, variants, started, seconds, code))
    write_file(out, lambda tmp: nbformat.write(nb, str(tmp)))
    return {"out": str(out), "seconds": seconds, "bytes": out.stat().st_size,
            "images": sum("image/png" in o.get("data", {}) for c in nb.cells for o in c.get("outputs", []))}
