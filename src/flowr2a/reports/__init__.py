"""The paper's tables and figures, regenerated from the run store only (`report.py`)."""
