"""Lightning glue: the data module, the FlowR2A LightningModule, callbacks."""
