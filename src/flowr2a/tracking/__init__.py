"""Run records, the run store and config fingerprints."""
