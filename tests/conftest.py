"""Suite-wide test settings: the property tests draw the same examples on every run and machine, so a
suite that passes once passes again (``derandomize``); each test's own ``@settings`` still sets its
example count."""

try:
    from hypothesis import settings
except ImportError:  # environments without the property-test dependency
    pass
else:
    settings.register_profile("deterministic", derandomize=True)
    settings.load_profile("deterministic")
