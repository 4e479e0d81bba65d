"""One benchmark measurement in its own process: ``python -m benchmarks._child MODULE TASK``.

Prints the result as one JSON line (its peak RSS is this process's own).
"""

from __future__ import annotations

import importlib
import json
import sys

if __name__ == "__main__":
    module, task = sys.argv[1], json.loads(sys.argv[2])
    result = importlib.import_module(f"benchmarks.{module}").measure(task)
    print(json.dumps(result))
