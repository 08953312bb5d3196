"""The results page of the documentation, rendered from the files measured runs wrote.

Its numbers come only from what `ioc report --out` (report.json), `ioc fit --out` (fit.json) and
`ioc dev bench --json` wrote, with the version and commit of the code that ran: regenerated, the
page cannot drift from the code; hand-edited, it would.
"""

from __future__ import annotations

import json
from pathlib import Path

from forward.weights import weight_columns
from ioc.storage.atomic import write_file
from ioc.errors import IocError
from ioc.mocap.subjects import COHORTS
from ioc.provenance import code_version
from ioc.study.table_i import CHECKS

# The stance foot's roll-over against the person's (ioc.simulation.stance): column, bar.
STANCE_BARS = (("heel_off_error_pct", 5.0), ("stance_knee_min_diff_deg", 5.0), ("toe_off_ankle_diff_deg", 8.0))

HEADER = ("# Results\n\n*Written by `ioc dev results` ({provenance}) from measured runs, each section with the "
          "code it was measured on; do not edit by hand: rerun the command a section names, then `ioc dev results` "
          "on the outputs.*\n")


def write_results_page(report_dirs: list[Path], fit_dirs: list[Path], bench_json: Path | None,
                       out: Path, criteria_dirs: list[Path] = ()) -> Path:
    """Render the page from report, fit and criteria output directories and a bench JSON; written whole or not at all."""
    if not report_dirs and not fit_dirs and bench_json is None and not criteria_dirs:
        raise IocError("nothing to render: give --report, --fit, --criteria or --bench (the outputs of measured runs)")
    sections = [HEADER.format(provenance=code_version())]
    sections += [_report_section(_read_json(d / "report.json", "ioc report --out"), d) for d in report_dirs]
    sections += [_cohort_section(_read_json(d / "cohort.json", "ioc fit --cohort --out")) if (d / "cohort.json").exists()
                 else _fit_section(_read_json(d / "fit.json", "ioc fit --out")) for d in fit_dirs]
    sections += [_criteria_section(_read_json(d / "criteria.json", "ioc criteria --out"), d) for d in criteria_dirs]
    if bench_json is not None:
        sections.append(_bench_section(_read_json(bench_json, "ioc dev bench --json")))
    text = "\n".join(sections)
    write_file(out, lambda tmp: tmp.write_text(text))
    return out


def _read_json(path: Path, written_by: str):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise IocError(f"{path} does not exist: give a directory (or file) that `{written_by}` wrote") from None
    except json.JSONDecodeError as error:
        raise IocError(f"{path} is not valid JSON ({error}): rerun `{written_by}`") from None


def _measured_on(summary: dict) -> str:
    return f"measured on {summary['code']}" if "code" in summary else "code version not recorded"


def _table(header: tuple[str, ...], rows: list[tuple]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _report_section(report: dict, directory: Path) -> str:
    subjects = report["subjects"]
    n_converged = len(report["converged"])
    who = f"--cohort {report['cohort']}" if report["cohort"] in COHORTS else f"--subjects {report['cohort']}"
    model = f" --model {report['model']}" if report.get("model", "human") != "human" else ""
    command = (f"ioc report {who} --trial {report['trial']} --weights {report['weights_name']} --contacts "
               f"{report['contacts']}{model} --dt {report['dt_s']} --max-iterations {report['max_iterations']} "
               f"--out {directory.name}")
    text = [f"## {report['title']}\n",
            f"`{command}` ({_measured_on(report)}): {n_converged}/{len(subjects)} converged. Table I difference (the paper's "
            f"|mean sim − mean ref| per rotation) **{report['table_i_difference_deg']:.1f}°**; mean over subjects "
            f"of |ROM sim − ROM ref| **{report['mean_abs_rom_diff_deg']:.1f}°**; mean angle RMSE of the 12 rotations "
            f"**{sum(s['rmse_deg'] for s in subjects) / len(subjects):.2f}°**.\n",
            _stance_line(subjects)]
    text.append(_table(("rotation", "simulation (deg)", "reference (deg)", "difference (deg)", "t-test p",
                        "Shapiro-Wilk p"),
                       [(r["rotation"], f"{r['sim_mean_deg']:.1f} ± {r['sim_sd_deg']:.1f}",
                         f"{r['ref_mean_deg']:.1f} ± {r['ref_sd_deg']:.1f}", f"{r['diff_mean_deg']:+.1f}",
                         f"{r['t_test_p']:.3f}", f"{r['shapiro_p']:.3f}") for r in report["table"]]))
    rows = []
    for name, (column, passes) in CHECKS.items():
        values = [s[column] for s in subjects]
        failing = [s["subject"] for s in subjects if not passes(s[column])]
        rows.append((name, f"{len(subjects) - len(failing)}/{len(subjects)}",
                     f"{min(values):.3g} .. {max(values):.3g}", ", ".join(failing) or "-"))
    text.append("\n" + _table(("check", "pass", "range over subjects", "failing"), rows))
    unconverged = [(s["subject"], s["iterations"], s["reason"]) for s in subjects if not s["converged"]]
    if unconverged:
        text.append("\nNot converged: " + "; ".join(f"{s} ({i} iterations: {r})" for s, i, r in unconverged) + ".\n")
    return "\n".join(text)


def _stance_line(subjects: list[dict]) -> str:
    """How many subjects roll over the stance foot as the person does (ioc.simulation.stance), with the bars' margins."""
    n = len(subjects)
    counts = [sum(abs(s[column]) <= bar for s in subjects) for column, bar in STANCE_BARS]
    return (f"The stance foot against the person's (the worse side): heel off within 5 % of the cycle on "
            f"{counts[0]}/{n}, the stance knee's minimum flexion within 5° on {counts[1]}/{n}, the ankle at toe off "
            f"within 8° on {counts[2]}/{n}.\n")


def _fit_section(fit: dict) -> str:
    kkt = weight_columns(fit.get("kkt_weights") or {})
    fitted = weight_columns(fit["weights"])
    rows = [(name, f"{fit['paper_weights'][name.rsplit('/', 1)[-1]]:.3g}", f"{kkt[name]:.3g}" if name in kkt else "-",
             f"{value:.3g}") for name, value in fitted.items()]
    text = [f"## `ioc fit --subject {fit['subject']} --trial {fit['trial']} --method {fit['method']} "
            f"--contacts {fit['contacts']}"
            + (f" --model {fit['model']}" if fit.get("model", "human") != "human" else "") + "`\n",
            f"Weights the fit chose: {fit['chosen']}; KKT relative residual {fit['kkt_residual']:.3g}."
            if fit.get("kkt_residual") is not None else f"Weights the fit chose: {fit['chosen']}.",
            f"Measured on {fit.get('code', 'an unrecorded version')}. "
            f"Final solve {'converged' if fit['converged'] else 'NOT converged'}; {fit['n_solves']} forward "
            f"solves, {fit['fit_time_s']:.0f} s. Angle RMSE of the 12 Table I rotations: fitted "
            f"**{fit['rmse_deg_fitted']:.2f}°**, paper {fit['rmse_deg_paper']:.2f}°; mean |ROM difference|: "
            f"fitted {fit['mean_abs_rom_diff_fitted_deg']:.2f}°, paper {fit['mean_abs_rom_diff_paper_deg']:.2f}°.\n",
            _table(("weight", "paper", "KKT", "fitted"), rows)]
    return "\n".join(text)


def _p_value(p: float | None) -> str:
    return f"p = {p:.3g}" if p is not None else "not run (fewer than 3 subjects)"


def _cohort_section(cohort: dict) -> str:
    fits = cohort["subjects"]
    first = next(f for f in fits if "error" not in f)
    test = "rmse_deg_test_fitted" in first
    columns = ("rmse_deg_fitted", "rmse_deg_paper", "mean_abs_rom_diff_fitted_deg", "mean_abs_rom_diff_paper_deg",
               *(("rmse_deg_test_fitted", "rmse_deg_test_paper") if test else ()))
    kkt = first.get("kkt_residual") is not None
    if kkt:
        columns += ("kkt_residual",)
    rows = [(f["subject"], *("-" for _ in columns), f"no result: {f['error']}", "-") if "error" in f else
            (f["subject"], *(f"{f[k]:.2f}" for k in columns), "yes" if f["converged"] else "NO",
             f"{f['fit_time_s']:.0f}") for f in fits]
    header = ("subject", "RMSE fitted", "RMSE paper", "|ROM diff| fitted", "|ROM diff| paper",
              *((f"{first['test_trial']} RMSE fitted", f"{first['test_trial']} RMSE paper") if test else ()),
              *(("KKT relative residual",) if kkt else ()), "converged", "fit s")
    who = f"--cohort {cohort['cohort']}" if "cohort" in cohort else f"({len(fits)} subjects)"
    plan = (f" --contacts {first['contacts']}" if first.get("contacts") else "") + (
        f" --model {first['model']}" if first.get("model", "human") != "human" else "") + (
        f" --criteria {first['criteria']}" if first.get("criteria", "paper") != "paper" else "")
    lines = [f"## `ioc fit {who} --trial {first['trial']} --method {first['method']}{plan}"
             + (f" --test-trial {first['test_trial']}`\n" if test else "`\n"),
             f"{_measured_on(first).capitalize()}. {sum(f['converged'] for f in fits)}/{len(fits)} fits converged "
             f"(every final solve). Mean angle RMSE fitted **{cohort['mean_rmse_deg_fitted']:.2f}°**, paper "
             f"{cohort['mean_rmse_deg_paper']:.2f}° (lower on {cohort['subjects_better_than_paper']}/{len(fits)}, "
             f"paired t-test {_p_value(cohort['rmse_paired_t_test_p'])}); mean |ROM difference| fitted "
             f"{cohort['mean_abs_rom_diff_fitted_deg']:.2f}°, paper {cohort['mean_abs_rom_diff_paper_deg']:.2f}°."
             + (f" On the {first['test_trial']} trials (never seen by the fits): fitted "
                f"{cohort['mean_rmse_deg_test_fitted']:.2f}°, paper {cohort['mean_rmse_deg_test_paper']:.2f}° "
                f"(lower on {cohort['test_subjects_better_than_paper']}/{len(fits)})." if test else "") + "\n",
             _table(header, rows)]
    return "\n".join(lines)


def _bench_section(bench: dict) -> str:
    def value(v: float) -> str:
        if float(v).is_integer():
            return f"{v:.0f}"
        return f"{v:.3f}" if abs(v) >= 0.01 else f"{v:.2e}"

    return (f"## `ioc dev bench`\n\n{_measured_on(bench).capitalize()}, the machine otherwise idle.\n\n"
            + _table(("what", "value", "unit"), [(r["what"], value(r["value"]), r["unit"]) for r in bench["rows"]]))


def _criteria_section(data: dict, directory: Path) -> str:
    """`ioc criteria`'s table and summary, as its Markdown, under the command that measured it."""
    import pandas as pd

    from ioc.outputs.criteria import criteria_markdown

    body = criteria_markdown(pd.DataFrame(data["criteria"]), data).split("\n", 1)[1]
    who = f"--cohort {data['cohort']}" if data["cohort"] in COHORTS else f"--subjects {data['cohort']}"
    return (f"## `ioc criteria {who} --out {directory.name}`\n\n"
            f"{_measured_on(data).capitalize()}.\n" + body)
