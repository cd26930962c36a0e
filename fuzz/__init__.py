"""Coverage-guided fuzzing of everything geoswarm parses from outside (atheris).

Each module of `fuzz.targets` builds one harness: a `one_input(bytes)` that feeds the
bytes to one loader or decoder, and the real valid inputs that seed its corpus. The
only outcomes a harness allows are a parsed value or the module's own documented
error (a `SwarmError` subclass, a codec rejection, `rf.RFFormatError`); anything else
escapes to libFuzzer as a finding. `python -m fuzz.run --target NAME` runs one
harness for a bounded number of executions or seconds and prints its figures as
JSON (docs/fuzzing.md).
"""
