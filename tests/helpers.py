"""What tests across the tree share."""

from __future__ import annotations

import subprocess
import sys


def error_without(library: str, statements: str) -> str:
    """In a fresh interpreter where ``library`` cannot be imported: run ``statements`` and return the message of
    the ImportError they raise ('' if none), as a missing optional extra would show it."""
    body = "".join(f"    {line}\n" for line in statements.strip().splitlines())
    script = (f"import sys\nsys.modules[{library!r}] = None\ntry:\n{body}"
              "except ImportError as exc:\n    print(exc)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    return out.stdout.strip()
