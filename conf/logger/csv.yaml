kind: csv  # csv | tensorboard | mlflow (lightning.pytorch.loggers)
