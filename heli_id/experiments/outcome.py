"""The records of one experiment run, shared by the layers that make, store and show them:
:class:`ExperimentResult` (what an experiment's fit returns) and :class:`Outcome` (a run
end to end: the result, the parameter set written, the records, the provenance).

Plain data, defined here, below the experiments (:mod:`heli_id.experiments.base`), the
runner (:mod:`heli_id.workflows.runner`) and the batch cache (:mod:`heli_id.workflows.batch.cache`), which all
import them from here."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable

from heli_id.io.params import Parameter, ParameterSet
from heli_id.io.record import Record
from heli_id.report.figures import Figure, Table


@dataclass(kw_only=True)
class ExperimentResult:
    experiment: str
    parameters: dict[str, Parameter]
    diagnostics: dict[str, Any] = field(default_factory=dict)
    matrices: dict[str, dict[str, Any]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    options: dict[str, Any] = field(default_factory=dict)
    upstream_used: dict[str, Parameter] = field(default_factory=dict)
    # figures that cost computation of their own (cost profiles): drawn only with a report
    deferred: list[Callable[[], list[Figure]]] = field(default_factory=list)

    def all_figures(self) -> list[Figure]:
        return list(self.figures) + [f for make in self.deferred for f in make()]

    def materialized(self) -> "ExperimentResult":
        """The same result with the deferred figures computed (plain data throughout)."""
        return replace(self, figures=self.all_figures(), deferred=[])


@dataclass
class Outcome:
    experiment: str
    result: ExperimentResult
    params: ParameterSet          # upstream + identified, with provenance: the -o file
    records: list[Record]
    provenance: dict[str, Any]
    inputs: list[str] = field(default_factory=list)   # every file the run read: never written

    def figures(self):
        """Every figure, the deferred ones (cost profiles) computed now."""
        return self.result.all_figures()

    def summary(self):
        """Page 1 of the report as plain values (:class:`heli_id.report.summary.Summary`)."""
        from heli_id.report.document import outcome_facts
        from heli_id.report.adapters import facts_summary

        return facts_summary(outcome_facts(self))

    def document(self, figures=None, title: str | None = None):
        """The report of this run (``figures``: already computed ones, to draw them once)."""
        from heli_id.report.document import from_outcome

        return from_outcome(self, title,
                            figures=(lambda: figures) if figures is not None else None)
