"""`logger=mlflow`: a run's training curves logged live into the MLflow run that mirrors its record.

The MLflow run is the one `flowr2a.tracking.mlflow_mirror` keeps for the record (found or created by the
tag `flowr2a.run_id`), so the curves, the record's knobs and metrics and its artifacts end up in one MLflow
run. At the end of the tracked run (done, failed or pruned) the record is mirrored into it (`mirror_run`).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from lightning.pytorch.loggers import MLFlowLogger
from omegaconf import DictConfig

from flowr2a.tracking.mlflow_mirror import CURVES_TAG, Mirror, default_uri, open_client
from flowr2a.tracking.run_record import RECORD_NAME
from flowr2a.tracking.run_store import read_record


class RecordMLFlowLogger(MLFlowLogger):
    """Lightning's MLFlowLogger, less what the record does better, and never the cause of a failed run:
    - the params are the record's training and inference knobs (not the module's nested hyper-parameters,
      whose long values MLflow would truncate);
    - the run's status is the record's, set when the run ends (not FINISHED when fitting ends: the
      evaluation still follows, and may fail);
    - a failed write (server gone, database locked) is said once and ends the live logging; the CSV log
      beside the record goes on, and the next export replays what is missing from it."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.broken: str | None = None

    def log_hyperparams(self, params, *args, **kwargs) -> None:
        pass

    def log_metrics(self, metrics, step=None) -> None:
        if self.broken:
            return
        try:
            super().log_metrics(metrics, step)
        except Exception as error:
            self.broken = f"{type(error).__name__}: {error}"
            print(f"warning: MLflow logging stopped ({self.broken}); the CSV log goes on")

    def finalize(self, status: str = "success") -> None:
        """A fit that ended with every point logged marks the curves as logged (else an export replays the
        CSV log's missing points)."""
        if status == "success" and not self.broken and self._initialized:
            with contextlib.suppress(Exception):
                self.experiment.set_tag(self.run_id, CURVES_TAG, "lightning")


def store_uri(cfg: DictConfig) -> str:
    """The MLflow tracking URI of this config: `logger.tracking_uri`, else the run store's own."""
    return cfg.logger.get("tracking_uri") or default_uri(Path(cfg.tracking.root).resolve())


def mlflow_logger(cfg: DictConfig, run_dir: Path) -> RecordMLFlowLogger | None:
    """The logger of the run in `run_dir`, writing into its record's MLflow run; None (said, with the CSV
    log going on) when the MLflow store cannot be reached."""
    uri = store_uri(cfg)
    try:
        client = open_client(uri)
        run, _ = Mirror(client, uri).run_for(read_record(run_dir / RECORD_NAME))
    except Exception as error:
        print(
            f"warning: no live MLflow logging for {run_dir.name} ({type(error).__name__}: {error}); CSV only"
        )
        return None
    return RecordMLFlowLogger(tracking_uri=uri, run_id=run.info.run_id)


def mirror_run(cfg: DictConfig, run_dir: Path) -> None:
    """Mirror the ended run's record into MLflow. A failure here never changes the run's outcome: it is said,
    with the command that exports the run again."""
    uri = store_uri(cfg)
    try:
        Mirror(open_client(uri), uri).export(read_record(run_dir / RECORD_NAME))
    except Exception as error:
        print(
            f"warning: the run {run_dir.name} could not be mirrored into MLflow ({type(error).__name__}: "
            f"{error}); `python runs.py mlflow --root {cfg.tracking.root} --uri {uri}` exports it again"
        )
