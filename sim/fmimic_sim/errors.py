"""Errors of the simulation package: each says what was wrong and with which value."""


class SimError(Exception):
    """Base class of every error fmimic_sim raises on bad input."""


class UnknownTaskError(SimError):
    def __init__(self, task: str, known: list[str]):
        super().__init__(f"unknown task {task!r}; known tasks: {', '.join(known)}")
        self.task = task


class UnknownVariantError(SimError):
    def __init__(self, task: str, variant: str, known: tuple[str, ...]):
        super().__init__(f"task {task!r} has no variant {variant!r}; variants: {', '.join(known)}")
        self.variant = variant


class BadSeedError(SimError):
    def __init__(self, seed: object):
        super().__init__(f"seed must be a non-negative integer, got {seed!r}")
        self.seed = seed


class BadConfigError(SimError):
    def __init__(self, task: str, message: str):
        super().__init__(f"bad config for task {task!r}: {message}")
