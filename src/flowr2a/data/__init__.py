"""The dense action-reward dataset: vocabulary, model inputs and targets, labeling, store, pair draws."""
