"""`affordhub study report`: the preference of each model over each other (the paper's Table I form).

For a pair (A, B), each worker's preference for A is the share of their A-vs-B questions where they chose A's
goal. The table gives the mean and the standard deviation (ddof 1) of that share over workers, as the paper
does ("averaged over 40 workers"), a 95% Student-t interval of the mean over workers, and the pooled share of
all trials with its 95% Wilson interval. Workers who fail the attention checks (a model goal against pure
noise) or answered fewer than the minimum number of questions (default: every question) are left out of the
main table and reported separately. The report also lists each worker's completion code (to check the codes
submitted on a crowd platform) and the median time from serving a question to its answer, measured by the server.
"""

from __future__ import annotations

import itertools
import math
import sqlite3
import statistics
from collections import defaultdict
from pathlib import Path

from affordhub.evaluation.stats import wilson_interval
from affordhub.study.manifest import Study, StudyError
from affordhub.study.store import AnswerStore
from affordhub.utils.files import write_json_atomic, write_text_atomic


def _t_quantile_975(dof: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


def pair_preferences(study: Study, answers, workers: set[str]) -> list[dict]:
    """One entry per ordered pair (model, over) of the study's pair questions, over the given workers."""
    questions = {q.id: q for q in study.questions if q.kind == "pair"}
    # per_worker[(a, b)][worker] = [chose a, trials] with a, b in the study's model order
    per_worker: dict[tuple[str, str], dict[str, list[int]]] = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    for answer in answers:
        q = questions.get(answer.question_id)
        if q is None or answer.worker_id not in workers:
            continue
        for model, other in ((q.left_model, q.right_model), (q.right_model, q.left_model)):
            counts = per_worker[(model, other)][answer.worker_id]
            counts[0] += answer.chosen_model == model
            counts[1] += 1
    entries = []
    for model, other in itertools.permutations(study.model_names, 2):
        counts = per_worker.get((model, other), {})
        shares = [100.0 * chose / trials for chose, trials in counts.values()]
        chose = sum(c for c, _ in counts.values())
        trials = sum(t for _, t in counts.values())
        entry = {
            "model": model,
            "over": other,
            "n_workers": len(shares),
            "chosen": chose,
            "trials": trials,
            "mean": None,
            "std": None,
            "ci95": None,
            "pooled": None,
            "pooled_ci95": None,
            "per_worker": {w: {"chosen": c, "trials": t} for w, (c, t) in sorted(counts.items())},
        }
        if shares:
            mean = sum(shares) / len(shares)
            entry["mean"] = round(mean, 2)
            if len(shares) > 1:
                std = math.sqrt(sum((s - mean) ** 2 for s in shares) / (len(shares) - 1))
                half = _t_quantile_975(len(shares) - 1) * std / math.sqrt(len(shares))
                entry["std"] = round(std, 2)
                entry["ci95"] = [round(max(0.0, mean - half), 2), round(min(100.0, mean + half), 2)]
            low, high = wilson_interval(chose, trials)
            entry["pooled"] = round(100.0 * chose / trials, 2)
            entry["pooled_ci95"] = [round(100 * low, 2), round(100 * high, 2)]
        if trials:
            entries.append(entry)
    return entries


def attention_results(study: Study, answers) -> dict[str, dict]:
    """worker -> {"passed": n, "answered": n} over the attention checks."""
    checks = {q.id: q for q in study.questions if q.kind == "attention"}
    results: dict[str, dict] = {}
    for answer in answers:
        q = checks.get(answer.question_id)
        if q is None:
            continue
        result = results.setdefault(answer.worker_id, {"passed": 0, "answered": 0})
        result["answered"] += 1
        result["passed"] += answer.choice == q.expected
    return results


def build_report(study: Study, min_attention: float = 1.0, min_answers: int | None = None) -> dict:
    """The report as a JSON-ready dict. Workers whose attention-check pass rate is below `min_attention`
    (a fraction) or who answered fewer than `min_answers` questions (None: every question of the study) are
    excluded from `preference`; `preference_all_workers` keeps everyone."""
    total = len(study.questions)
    min_answers = total if min_answers is None else min_answers
    if not 0 <= min_answers <= total:
        raise StudyError(f"the minimum number of answers per worker must be in [0, {total}], got {min_answers}")
    if not study.answers_path.is_file():
        raise StudyError(f"{study.answers_path}: file not found (the study's answers database)")
    store = AnswerStore(study.answers_path)
    try:
        answers = store.answers()
    except sqlite3.DatabaseError as error:
        raise StudyError(f"{study.answers_path}: not a usable answers database ({error})") from None
    workers = {a.worker_id for a in answers}
    per_worker = {w: sum(a.worker_id == w for a in answers) for w in sorted(workers)}
    try:
        codes = {w: store.completion_code(w) for w, n in per_worker.items() if n == total}
    except sqlite3.DatabaseError:  # no secret: the study was never served by a server that gives codes
        codes = {}
    attention = attention_results(study, answers)
    excluded = sorted(w for w, r in attention.items() if r["passed"] < min_attention * r["answered"])
    too_few = sorted(w for w, n in per_worker.items() if n < min_answers)
    kept = workers - set(excluded) - set(too_few)
    n_pair = sum(q.kind == "pair" for q in study.questions)
    elapsed = {w: [a.elapsed_ms for a in answers if a.worker_id == w and a.elapsed_ms is not None] for w in workers}
    report = {
        "study": str(study.root),
        "models": study.model_names,
        "n_pair_questions": n_pair,
        "n_attention_checks": total - n_pair,
        "n_workers": len(workers),
        "n_workers_kept": len(kept),
        "n_answers": len(answers),
        "n_answers_per_worker": per_worker,
        "answer_seconds_median": {w: round(statistics.median(v) / 1000, 2) for w, v in sorted(elapsed.items()) if v},
        "completion_codes": codes,
        "statistic": {
            "mean_std": "share of a worker's trials of the pair where the row model was chosen, mean and "
            "std (ddof 1) over workers, in %",
            "ci95": "Student-t 95% interval of the mean over workers",
            "pooled_ci95": "95% Wilson interval of the pooled share of trials",
            "answer_seconds_median": "per worker, median time from serving a question to its answer (server clock)",
        },
        "min_answers": {"min_answers": min_answers, "excluded_workers": too_few},
        "attention": {"min_pass_rate": min_attention, "workers": attention, "excluded_workers": excluded},
        "preference": pair_preferences(study, answers, kept),
    }
    if excluded or too_few:
        report["preference_all_workers"] = pair_preferences(study, answers, workers)
    return report


def _cell(entry: dict | None) -> str:
    if entry is None or entry["mean"] is None:
        return "–"
    std = "" if entry["std"] is None else f" ± {entry['std']:.1f}"
    return f"{entry['mean']:.1f}{std}"


def _interval(values) -> str:
    return "–" if values is None else f"[{values[0]:.1f}, {values[1]:.1f}]"


def _preference_tables(entries: list[dict], models: list[str]) -> list[str]:
    by_pair = {(e["model"], e["over"]): e for e in entries}
    lines = ["| | " + " | ".join(f"**{m}**" for m in models) + " |", "|---" * (len(models) + 1) + "|"]
    for row in models:
        cells = ["" if row == col else _cell(by_pair.get((row, col))) for col in models]
        lines.append(f"| **{row}** | " + " | ".join(cells) + " |")
    lines += [
        "",
        (
            "| model | over | mean ± std (workers) | 95% CI of the mean | workers | pooled | 95% Wilson (pooled) "
            "| chosen / trials |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in entries:
        pooled = "–" if e["pooled"] is None else f"{e['pooled']:.1f}"
        lines.append(
            f"| {e['model']} | {e['over']} | {_cell(e)} | {_interval(e['ci95'])} | {e['n_workers']} | "
            f"{pooled} | {_interval(e['pooled_ci95'])} | {e['chosen']} / {e['trials']} |"
        )
    return lines


def render_markdown(report: dict) -> str:
    """The report as markdown: the Table I form (row model preferred over column model, %), then per pair."""
    excluded = report["attention"]["excluded_workers"]
    too_few = report["min_answers"]["excluded_workers"]
    left_out = []
    if excluded:
        left_out.append(f"{len(excluded)} worker(s) who failed the attention checks")
    if too_few:
        left_out.append(f"{len(too_few)} worker(s) with fewer than {report['min_answers']['min_answers']} answers")
    lines = [
        f"# Perceptual study: {report['study']}",
        "",
        (
            f"{report['n_workers']} workers, {report['n_answers']} answers ({report['n_pair_questions']} model-pair "
            f"questions and {report['n_attention_checks']} attention checks per worker)."
        ),
        "",
        "## Preference (Table I form)",
        "",
        (
            "% of trials where workers chose the row model's goal over the column model's, mean ± std over workers"
            + (f", {' and '.join(left_out)} left out" if left_out else "")
            + "."
        ),
        "",
    ]
    lines += _preference_tables(report["preference"], report["models"])
    lines += ["", "95% CI of the mean: Student t over workers; pooled: all trials together, Wilson interval."]
    attention = report["attention"]
    if report["n_attention_checks"]:
        lines += [
            "",
            "## Attention checks",
            "",
            (
                f"Each check shows a model goal against pure noise; a worker is kept when they pass at least "
                f"{100 * attention['min_pass_rate']:.0f}% of the checks they answered."
            ),
            "",
            "| worker | passed / answered | kept |",
            "|---|---|---|",
        ]
        for worker, result in sorted(attention["workers"].items()):
            lines.append(
                f"| {worker} | {result['passed']} / {result['answered']} | {'no' if worker in excluded else 'yes'} |"
            )
    lines += ["", "## Workers", "", "| worker | answers | median s per answer | completion code | kept |"]
    lines.append("|---|---|---|---|---|")
    for worker, count in report["n_answers_per_worker"].items():
        median = report["answer_seconds_median"].get(worker)
        lines.append(
            f"| {worker} | {count} | {'–' if median is None else f'{median:.2f}'} | "
            f"{report['completion_codes'].get(worker, '–')} | {'no' if worker in excluded or worker in too_few else 'yes'} |"
        )
    if "preference_all_workers" in report:
        lines += ["", "## All workers, excluded ones included", ""]
        lines += _preference_tables(report["preference_all_workers"], report["models"])
    return "\n".join(lines) + "\n"


def write_report(
    study: Study, out: str | Path | None = None, min_attention: float = 1.0, min_answers: int | None = None
) -> tuple[Path, Path, dict]:
    """Write `report.md` and `report.json` into `out` (default: the study folder), each atomically."""
    report = build_report(study, min_attention, min_answers)
    folder = Path(out) if out else study.root
    markdown = write_text_atomic(folder / "report.md", render_markdown(report))
    json_path = write_json_atomic(folder / "report.json", report, indent=2, newline=True)
    return markdown, json_path, report
