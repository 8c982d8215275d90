"""Reports and figures: the only package that imports matplotlib (and only when drawing).

``figures`` and ``document`` are plain data; ``pdf`` draws them."""

from heli_id.report.document import Document, from_outcome
from heli_id.report.pdf import write_figures, write_report

__all__ = ["Document", "from_outcome", "write_report", "write_figures"]
