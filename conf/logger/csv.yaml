kind: csv  # csv | tensorboard (lightning.pytorch.loggers)
