"""Settings shared by every test folder.

Hypothesis runs derandomized (the examples of each property test are a fixed function of the test), so that
the default run — CI's test command — gives the same result on every machine and every run; a property
found violated is then found again.  No deadline: this 2-core machine is shared and a slow example is not a
failure.  To search fresh examples locally: ``pytest --hypothesis-profile=explore``.
"""

from hypothesis import settings

settings.register_profile("nanodrum", derandomize=True, deadline=None)
settings.register_profile("explore", deadline=None)
settings.load_profile("nanodrum")
