# logger=mlflow (pip install -e ".[ui]"): the training curves go live into MLflow, into the MLflow run that
# mirrors the run's record (knobs, metrics, tags, artifacts: `python runs.py mlflow`); the CSV log stays in
# the run folder. Browse: mlflow ui --backend-store-uri sqlite:///<tracking.root>/mlflow/mlflow.db
kind: mlflow
tracking_uri: null  # null: sqlite:///<tracking.root>/mlflow/mlflow.db; or any MLflow URI (http://host:5000)
