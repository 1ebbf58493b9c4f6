"""What a lab hands on, derived from a finished run folder: MDF4 for the automotive tools, the
folder as one archive, Parquet, and the signed test report (PDF). The CSVs stay the record."""

from .common import FORMATS, ExportError, export, finished_run

__all__ = ["FORMATS", "ExportError", "export", "finished_run"]
