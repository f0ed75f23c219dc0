"""What every test of the repository shares (pytest loads this file first, for tests/ and ros2_ws/src alike).

Hypothesis runs each property test with no per-example deadline. Its default of 200 ms is a timing check of the
test itself, not of the code under test, and a loaded machine fails it by chance: on the 2-core CI machine beside
other work, one joy_teleop example took 283 ms on its first call and 48 ms when Hypothesis replayed it, and the
test failed as "flaky". What a property test checks is its assertions; the tests that time something say so.
"""

from hypothesis import settings

settings.register_profile("repository", deadline=None)
settings.load_profile("repository")
