"""One module per task: NAME, TEXT, VARIANTS, default_config(), build(), success(), demonstrate()."""
