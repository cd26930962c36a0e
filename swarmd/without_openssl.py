"""Keep OpenSSL's libcrypto out of drone processes: imported first by their entry points.

A drone hashes with SHA-256 and BLAKE2b only, which CPython also builds in. Left alone,
`hashlib` (and numpy.random, through `secrets` and `hmac`) loads OpenSSL for them: 3.3 MiB
more resident memory in every one of a hundred drone processes, for nothing. Marking
`_hashlib` absent before anything imports it makes hashlib use its built-in versions,
as it does on a Python built without OpenSSL. A process that imported hashlib already
(a test runner, say) is left as it is.
"""

from __future__ import annotations

import sys

sys.modules.setdefault("_hashlib", None)  # type: ignore[arg-type]
