"""Reports and figures: the only package that imports matplotlib."""

from heli_id.report.pdf import write_report, write_figures

__all__ = ["write_report", "write_figures"]
