"""Table II's own options (the learner's are `affordhub.exploration.options.LearnerOptions`), declared once for
`run_table2` and `affordhub experiment table2`."""

from __future__ import annotations

from dataclasses import dataclass

from affordhub.experiments.table2.budgets import BUDGETS
from affordhub.utils.options import option

METHOD_ORDER = ("ours", "cvae", "pix2pix", "curiosity", "oracle", "none")
REFERENCES = ("scripted", "random")
STATE_FILE = "table2_state.json"


def _budgets_say(field: str) -> str:
    """ "the budget's: small 40, full 300" for a `Budget` field."""
    return "the budget's: " + ", ".join(f"{name} {getattr(BUDGETS[name], field)}" for name in ("small", "full"))


@dataclass(frozen=True)
class Table2Options:
    """What Table II runs and how: its budget (and the exploration resized), rows, models, processes, outputs."""

    budget: str = option(
        "small",
        "experiment size (small: about 15 min on 2 cores, full: about 2 h, toy: for tests)",
        choices=tuple(BUDGETS),
    )
    seeds: int | None = option(None, f"seeds per method (default: {_budgets_say('seeds')})", metavar="N")
    methods: str = option(",".join(METHOD_ORDER), "comma-separated rows to run (default: all six)")
    episodes: int | None = option(
        None, f"exploration episodes per method and seed (default: {_budgets_say('explore_episodes')})", metavar="N"
    )
    episodes_per_round: int | None = option(
        None,
        f"episodes explored between two rounds of BC updates (default: {_budgets_say('episodes_per_round')})",
        metavar="N",
    )
    updates_per_round: int | None = option(
        None, f"BC updates after every round (default: {_budgets_say('updates_per_round')})", metavar="N"
    )
    model: str | None = option(None, "use this affordance policy (goals + encoder) instead of training one")
    cvae: str | None = option(None, "use this CVAE goal model instead of training one")
    pix2pix: str | None = option(None, "use this Pix2Pix goal model instead of training one")
    workers: int = option(2, "processes for exploration, evaluation and data (default: 2)")
    rows_at_once: int | None = option(
        None,
        "rows (method and seed) explored and evaluated side by side, each with WORKERS // K processes; the results do "
        "not depend on it (default: --workers; 1: one row at a time with all the workers)",
        metavar="K",
    )
    resume: bool = option(False, "continue an interrupted experiment in --out")
    no_datasets: bool = option(
        False,
        "do not export each row's exploration as a LeRobot dataset (RUN/dataset), about a quarter of a row's "
        "exploration time; the table does not depend on it",
    )
    no_progress: bool = option(False, "no progress bars")

    @property
    def method_names(self) -> tuple[str, ...]:
        """The rows' methods, in the order given."""
        return tuple(m.strip() for m in self.methods.split(",") if m.strip())
