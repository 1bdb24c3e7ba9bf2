"""Output: sample streams and reports in; leg-length files (CSV, NPY, Parquet), numeric CSV
tables and leg plots out."""
