"""What a lab hands on, derived from a finished run folder: MDF4 for the automotive tools, the
folder as one archive, Parquet, and the signed test report (PDF). The CSVs stay the record."""

FORMAT_NAMES = ("mdf4", "csv-zip", "parquet")   # formats.FORMATS, named here for the CLI without importing them
