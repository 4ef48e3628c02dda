"""The tuning study: an Optuna study and its best parameters against the presets."""
