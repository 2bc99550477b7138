"""npz: numpy's own archive of arrays, ``np.load("flight.npz")`` in one line.

Chosen over Arrow/Parquet because the flight is a set of n-dimensional float64 arrays (time ×
drone × axis) that npz stores as they are, with their shapes, at memory speed and with no
dependency beyond numpy; pandas users get a table with
``pd.DataFrame(f["positions"].reshape(-1, 3))``. Stored uncompressed: flights are trajectories
whose float64 digits compress poorly, and writing stays near memcpy speed. ``summary`` holds
the status, message, metrics and warnings as a JSON string (no pickled objects:
``allow_pickle`` can stay False).
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np

from quadcore import Flight

from ._data import OutputFormat, OutputOptions, arrays, summary


def write(flight: Flight, opts: OutputOptions) -> bytes:
    buf = io.BytesIO()
    data: dict[str, Any] = {**arrays(flight, opts), "summary": np.array(json.dumps(summary(flight)))}
    np.savez(buf, **data)
    return buf.getvalue()


FORMAT = OutputFormat("npz", "application/x-npz", ".npz", write, "numpy archive: np.load(file) gives t, positions, … and a JSON summary")
